/* ----------------------------------------------------------------------
   demcross styles for LIGGGHTS-PUBLIC 3.8 (LAMMPS-derived)

   Pair style linear/friction: the contact part of the parallel-bond law
   (demcross/laws/parallel_bond.py; docs/laws.md has the discrete
   algorithm), acting between any two overlapping spheres, bonded or not:

     normal   F_n = k_n * pi * min(ri,rj)^2 * overlap, pushing only
     shear    F_s incremental, k_s * pi * min(ri,rj)^2 per unit of the
              relative shear displacement at the contact point, slipping
              at |F_s| = mu * F_n (Coulomb)

     pair_style linear/friction KN KS MU
     pair_coeff * *

   The shear force of each touching pair is history, held by fix
   pair/history. LIGGGHTS keeps a pair's history with its atoms only when
   pair forces are computed without Newton's third law across processes
   (its granular neighbour list then holds a pair of atoms on two
   processes on both): the style needs `newton off on` (pair off, bond on)
   and the ghost atoms' velocities (`communicate single vel yes`).

   SPDX-License-Identifier: GPL-2.0-or-later
   This program is free software; you can redistribute it and/or modify it
   under the terms of the GNU General Public License as published by the
   Free Software Foundation; either version 2 of the License, or (at your
   option) any later version. It is distributed WITHOUT ANY WARRANTY; see
   the GNU General Public License for details.
------------------------------------------------------------------------- */

#ifdef PAIR_CLASS

PairStyle(linear/friction,PairLinearFriction)

#else

#ifndef LMP_PAIR_LINEAR_FRICTION_H
#define LMP_PAIR_LINEAR_FRICTION_H

#include "pair.h"

namespace LAMMPS_NS {

class PairLinearFriction : public Pair {
 public:
  PairLinearFriction(class LAMMPS *);
  virtual ~PairLinearFriction();

  virtual void compute(int, int);
  void settings(int, char **);
  void coeff(int, char **);
  void init_style();
  double init_one(int, int);
  void write_restart(FILE *) {}
  void read_restart(FILE *, const int, const int) {}

  // values of history per pair: the shear force on its second atom (3), the normal of the step it
  // belongs to (3), whose plane it follows; both change sign with the pair's order (fix pair/history)
  static const int HISTORY = 6;

 protected:
  double k_n, k_s, mu;
  double max_radius;
  class FixPairHistory *history;

  void allocate();

  // up to BLOCK (contact_lanes.h's WIDTH) listed pairs that may touch: atom i, its neighbour index jj, atom j
  enum { BLOCK = 4 };
  struct PairBlock {
    int count, i[BLOCK], jj[BLOCK], j[BLOCK];
  };
  void part(int i, int jj);
  void step_block(const PairBlock &block, bool increment);
};

}

#endif
#endif

/* ERROR/WARNING messages:

E: Illegal pair_style command

pair_style linear/friction KN KS MU: stiffnesses per unit area (Pa/m) and the
Coulomb coefficient, none negative.

E: Pair style linear/friction requires newton pair off

Its contact history is kept per process (newton off on: pair off, bond on).

E: Pair style linear/friction requires ghost velocities (communicate single vel yes)

E: Pair style linear/friction requires fix pair/history

*/
