/* ----------------------------------------------------------------------
   demcross styles for LIGGGHTS-PUBLIC 3.8 (LAMMPS-derived)

   Fix platens: two platens normal to z, below and above the specimen, that
   only push: a sphere of radius r whose centre is at distance h inside the
   platen's side is pushed with k_w * pi * r^2 * (r - h), also when h < 0
   (its centre has passed the platen). The platens' heights at every step
   come from a file, the same platen path the other engines are given
   (demcross.law.platen_travel): a header line, then rows "step,bottom_z,top_z"
   for steps 0, 1, 2, ...; forces at step n use row n.

     fix ID group platens path FILE stiffness KW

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

#include <vector>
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
  double wall_stiffness;
  std::vector<double> path_bottom, path_top;  // platen heights at steps 0, 1, ...

  double local_forces[2];
  double total_forces[2];
  bool forces_summed;

  void read_path(const char *);
  int path_row();
};

}

#endif
#endif

/* ERROR/WARNING messages:

E: Illegal fix platens command

fix ID group platens path FILE stiffness KW

E: Fix platens cannot open platen path file %s

E: Fix platens: platen path file %s row %d is not '%d,bottom_z,top_z'

E: Fix platens: the run goes beyond the last step of its platen path file

E: Fix platens requires atom attribute radius

Use an atom style with per-atom radius, e.g. hybrid sphere bond.

*/
