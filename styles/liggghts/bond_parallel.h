/* ----------------------------------------------------------------------
   demcross styles for LIGGGHTS-PUBLIC 3.8 (LAMMPS-derived)

   Bond style parallel: Potyondy & Cundall's parallel bond (PFC's
   linearpbond with inactive dashpots and a reference gap of zero), the
   bond part of demcross's parallel-bond law (demcross/laws/parallel_bond.py;
   docs/laws.md has the discrete algorithm this implements). A bond of
   radius R = RATIO * min(ri,rj), A = pi R^2, I = pi R^4 / 4, J = 2 I,
   carries a normal force, a shear force, a twisting and a bending moment,
   all incremental from the relative motion at the contact point, the
   shear force and bending moment carried with the contact plane; it breaks
   in tension when F_n/A + |M_b| R/I exceeds TENSILE, else in shear when
   |F_s|/A + |M_t| R/J exceeds COHESION - (F_n/A) TANPHI, tested after the
   step's update, and then no longer acts, from that step on.

     bond_style parallel KN KS RATIO TENSILE COHESION TANPHI [log PREFIX]
     bond_coeff 1

   With `log PREFIX` each process writes the bonds it breaks to
   PREFIX.RANK.txt, one line each, in demcross's break-log format
   (demcross/events.py; as linear/breakable): step, both atoms' tags, the
   mode, the midpoint of the centres, then the normal and shear force and
   the two stresses the break test compared.

   TENSILE and COHESION take "none" (never). l0 and the bond's forces and
   moments are its bond history (fix bond/rest_lengths holds and moves it);
   contacts are pair style linear/friction's, acting beside the bond.

   SPDX-License-Identifier: GPL-2.0-or-later
   This program is free software; you can redistribute it and/or modify it
   under the terms of the GNU General Public License as published by the
   Free Software Foundation; either version 2 of the License, or (at your
   option) any later version. It is distributed WITHOUT ANY WARRANTY; see
   the GNU General Public License for details.
------------------------------------------------------------------------- */

#ifdef BOND_CLASS

BondStyle(parallel,BondParallel)

#else

#ifndef LMP_BOND_PARALLEL_H
#define LMP_BOND_PARALLEL_H

#include <stdio.h>
#include <vector>
#include "bond.h"
#include "breakable_bond.h"

namespace LAMMPS_NS {

class BondParallel : public Bond, public BreakableBond {
 public:
  BondParallel(class LAMMPS *);
  virtual ~BondParallel();
  virtual void compute(int, int);
  void settings(int, char **);
  void coeff(int, char **);
  void init_style();
  double equilibrium_distance(int);
  void write_restart(FILE *);
  void read_restart(FILE *);
  double single(int, double, int, int, double &);

  double broken_in_tension() const { return n_broken_tension; }
  double broken_in_compression() const { return 0.0; }
  double broken_in_shear() const { return n_broken_shear; }

  // the bond history of one bond (forces and moments on its second atom, demcross.laws.parallel_bond's
  // j): l0 (read by fix bond/rest_lengths; the law's forces are incremental and do not use it), the
  // normal force (tension positive), the shear force (3), the twisting moment about the normal, the
  // bending moment (3), and the normal of the step they belong to (3), whose plane they follow
  enum { L0 = 0, NORMAL_FORCE = 1, SHEAR = 2, TWIST = 5, BEND = 6, NORMAL = 9, HISTORY = 12 };

  // the constants of a bond's section (A, I, J of its radius, docs/laws.md)
  struct Section {
    double kn_area, ks_area, ks_polar, kn_second;  // k_n A, k_s A, k_s J, k_n I
    double inv_area, r_over_second, r_over_polar;  // 1/A, R/I, R/J
  };

 protected:
  double k_n, k_s, radius_ratio, tensile, cohesion, tan_phi;
  double n_broken_tension, n_broken_shear;
  class FixBondRestLengths *rest_lengths;
  std::vector<int> slot_of;  // per entry of the bond list: its slot in its atom's bond table
  std::vector<Section> section_of;  // per entry of the bond list

  void allocate();
  void map_list();
  void break_bond(int n, int i, int j, const char *mode, double fn, const double *shear, double twist,
                  const double *bend, const Section &s);
  void destroy_bond(int n, int i1, int i2);
  void step_block(const int *block, int count, bool increment);

  char *log_prefix;
  FILE *break_log;
  void open_break_log();
  void log_break(int i, int j, const char *mode, double normal_force, double shear_force, double sigma,
                 double tau);
};

}

#endif
#endif

/* ERROR/WARNING messages:

E: Illegal bond_style command

bond_style parallel KN KS RATIO TENSILE COHESION TANPHI: KN, KS >= 0,
RATIO > 0, TENSILE and COHESION > 0 or "none", TANPHI >= 0.

E: Bond style parallel cannot open its break log

E: Bond style parallel requires fix bond/rest_lengths (the bond history)

E: Bond style parallel requires newton_bond on

E: Bond style parallel requires atom style sphere and ghost velocities (communicate single vel yes)

E: Bond style parallel cannot restart: its history is not in restart files

*/
