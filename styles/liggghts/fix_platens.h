/* ----------------------------------------------------------------------
   demcross styles for LIGGGHTS-PUBLIC 3.8 (LAMMPS-derived)

   Fix platens: two platens normal to z, below and above the specimen, that
   only push: a sphere of radius r whose centre is at distance h inside the
   platen's side is pushed with k_w * pi * r^2 * (r - h), also when h < 0
   (its centre has passed the platen). Each platen moves toward the centre by
   s(t) = a*t^2/2 (accelerate A) or v*t (velocity V), with t = step*dt, so it
   is exactly at s(t) at every step boundary.

     fix ID group platens bottom Z0 top Z0 stiffness KW accelerate A
     fix ID group platens bottom Z0 top Z0 stiffness KW velocity V

   Global vector: 1 force on the bottom platen, 2 force on the top platen
   (both along z, compression positive), 3 bottom height, 4 top height.

   SPDX-License-Identifier: GPL-2.0-or-later
   This program is free software; you can redistribute it and/or modify it
   under the terms of the GNU General Public License as published by the
   Free Software Foundation; either version 2 of the License, or (at your
   option) any later version. It is distributed WITHOUT ANY WARRANTY; see
   the GNU General Public License for details.
------------------------------------------------------------------------- */

#ifdef FIX_CLASS

FixStyle(platens,FixPlatens)

#else

#ifndef LMP_FIX_PLATENS_H
#define LMP_FIX_PLATENS_H

#include "fix.h"

namespace LAMMPS_NS {

class FixPlatens : public Fix {
 public:
  FixPlatens(class LAMMPS *, int, char **);
  int setmask();
  void setup(int);
  void post_force(int);
  double compute_vector(int);

 private:
  double bottom_z0, top_z0;
  double wall_stiffness;
  bool accelerate;
  double rate;  // acceleration or velocity, by `accelerate`

  double local_forces[2];
  double total_forces[2];
  bool forces_summed;

  double travel() const;
};

}

#endif
#endif

/* ERROR/WARNING messages:

E: Illegal fix platens command

fix ID group platens bottom Z0 top Z0 stiffness KW accelerate A|velocity V

E: Fix platens requires atom attribute radius

Use an atom style with per-atom radius, e.g. hybrid sphere bond.

*/
