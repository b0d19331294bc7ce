/* ----------------------------------------------------------------------
   demcross styles for LIGGGHTS-PUBLIC 3.8 (LAMMPS-derived)

   Bond style linear/breakable: the bond of Nowicki's bonded-particle law,
   F = k * pi * min(ri,rj)^2 * (l - l0) along the centre line, l0 per bond
   in the bond history (one value per bond, held by fix bond/rest_lengths;
   a bond type has no coefficient), destroyed for good when
   l - l0 reaches the tension break distance or l0 - l reaches the
   compression break distance. With `log PREFIX` each process writes the
   bonds it breaks to PREFIX.RANK.txt, one line each: demcross's break log
   (demcross/events.py).

   While a bond holds, it cancels the repulsion pair style linear/area applied
   to the same pair, so the bond is the only force between its spheres; once
   broken, the pair repels like any other.

   SPDX-License-Identifier: GPL-2.0-or-later
   This program is free software; you can redistribute it and/or modify it
   under the terms of the GNU General Public License as published by the
   Free Software Foundation; either version 2 of the License, or (at your
   option) any later version. It is distributed WITHOUT ANY WARRANTY; see
   the GNU General Public License for details.
------------------------------------------------------------------------- */

#ifdef BOND_CLASS

BondStyle(linear/breakable,BondLinearBreakable)

#else

#ifndef LMP_BOND_LINEAR_BREAKABLE_H
#define LMP_BOND_LINEAR_BREAKABLE_H

#include <stdio.h>
#include "bond.h"
#include "breakable_bond.h"

namespace LAMMPS_NS {

class BondLinearBreakable : public Bond, public BreakableBond {
 public:
  BondLinearBreakable(class LAMMPS *);
  virtual ~BondLinearBreakable();
  virtual void compute(int, int);
  void settings(int, char **);
  void coeff(int, char **);
  void init_style();
  double equilibrium_distance(int);
  void write_restart(FILE *);
  void read_restart(FILE *);
  double single(int, double, int, int, double &);

  // Bonds this process has broken since the start; only meaningful summed
  // over all processes (compute bond/counts does that).
  double broken_in_tension() const { return n_broken_tension; }
  double broken_in_compression() const { return n_broken_compression; }
  double broken_in_shear() const { return 0.0; }

 protected:
  double k;
  double break_tension;
  double break_compression;
  double n_broken_tension;
  double n_broken_compression;
  class PairLinearArea *contact;
  class FixBondRestLengths *rest_lengths;
  char *log_prefix;  // `log PREFIX`: each process writes PREFIX.RANK.txt
  FILE *break_log;

  void allocate();
  double rest_length(int i, int j);
  void destroy_bond(int n, int i1, int i2);
  void remove_bond_entry(int i, int partner);
  void open_break_log();
  void log_break(int i1, int i2, const char *mode, double extension, double force);
};

}

#endif
#endif

/* ERROR/WARNING messages:

E: Illegal bond_style command

bond_style linear/breakable K TENSION COMPRESSION [log PREFIX]; TENSION and
COMPRESSION are break distances (length) or "none"; PREFIX names the break
log, PREFIX.RANK.txt per process.

E: Bond style linear/breakable cannot open its break log

E: Bond style linear/breakable requires pair style linear/area

The bond cancels the pair repulsion of its two spheres and needs to know it.

E: Bond style linear/breakable requires fix bond/rest_lengths (the rest length of each bond)

The rest lengths are bond history values that the fix reads and moves with
the atoms.

E: Bond style linear/breakable cannot restart: the rest lengths are not in restart files

E: Bond style linear/breakable requires newton_bond on

Each bond must be computed by one process only, or breaks would be counted
twice.

*/
