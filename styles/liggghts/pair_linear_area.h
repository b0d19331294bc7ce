/* ----------------------------------------------------------------------
   demcross styles for LIGGGHTS-PUBLIC 3.8 (LAMMPS-derived)

   Pair style linear/area: the repulsion of Nowicki's bonded-particle law,
   F = k_r * pi * min(ri,rj)^2 * overlap between overlapping spheres.

   SPDX-License-Identifier: GPL-2.0-or-later
   This program is free software; you can redistribute it and/or modify it
   under the terms of the GNU General Public License as published by the
   Free Software Foundation; either version 2 of the License, or (at your
   option) any later version. It is distributed WITHOUT ANY WARRANTY; see
   the GNU General Public License for details.
------------------------------------------------------------------------- */

#ifdef PAIR_CLASS

PairStyle(linear/area,PairLinearArea)

#else

#ifndef LMP_PAIR_LINEAR_AREA_H
#define LMP_PAIR_LINEAR_AREA_H

#include <cmath>
#include "pair.h"

namespace LAMMPS_NS {

class PairLinearArea : public Pair {
 public:
  PairLinearArea(class LAMMPS *);
  virtual ~PairLinearArea();

  virtual void compute(int, int);
  void settings(int, char **);
  void coeff(int, char **);
  void init_style();
  double init_one(int, int);
  void write_restart(FILE *) {}
  void read_restart(FILE *, const int, const int) {}
  double single(int, int, int, int, double, double, double, double &);
  void *extract(const char *, int &);

  // Magnitude of the repulsion of two spheres at centre distance r (0 when
  // apart). The bond style calls this too, to cancel exactly what compute()
  // applied to a still-bonded pair.
  inline double repulsion(double ri, double rj, double r) const
  {
    const double overlap = ri + rj - r;
    if (overlap <= 0.0) return 0.0;
    const double rmin = ri < rj ? ri : rj;
    return k_r * M_PI * rmin * rmin * overlap;
  }

 protected:
  double k_r;
  double max_radius;

  void allocate();
};

}

#endif
#endif

/* ERROR/WARNING messages:

E: Illegal pair_style command

pair_style linear/area takes one argument, the repulsion stiffness k_r (Pa/m).

E: Pair style linear/area requires atom attribute radius

Use an atom style with per-atom radius, e.g. hybrid sphere bond.

*/
