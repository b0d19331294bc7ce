/* ----------------------------------------------------------------------
   demcross styles for LIGGGHTS-PUBLIC 3.8 (LAMMPS-derived)

   SPDX-License-Identifier: GPL-2.0-or-later
   This program is free software; you can redistribute it and/or modify it
   under the terms of the GNU General Public License as published by the
   Free Software Foundation; either version 2 of the License, or (at your
   option) any later version. It is distributed WITHOUT ANY WARRANTY; see
   the GNU General Public License for details.
------------------------------------------------------------------------- */

#include <cmath>
#include <stdio.h>
#include <string.h>
#include "bond_linear_breakable.h"
#include "pair_linear_area.h"
#include "fix_bond_rest_lengths.h"
#include "atom.h"
#include "modify.h"
#include "neighbor.h"
#include "comm.h"
#include "force.h"
#include "memory.h"
#include "update.h"
#include "error.h"

using namespace LAMMPS_NS;

/* ---------------------------------------------------------------------- */

BondLinearBreakable::BondLinearBreakable(LAMMPS *lmp) : Bond(lmp)
{
  k = 0.0;
  break_tension = break_compression = INFINITY;
  n_broken_tension = n_broken_compression = 0.0;
  contact = NULL;
  rest_lengths = NULL;
  log_prefix = NULL;
  break_log = NULL;
  // One history value per bond, its rest length l0: LIGGGHTS copies it into neighbor->bondhistlist
  // beside each bond of the list; fix bond/rest_lengths holds it (atom->bond_hist).
  n_granhistory(1);
}

BondLinearBreakable::~BondLinearBreakable()
{
  if (allocated) memory->destroy(setflag);
  if (break_log) fclose(break_log);
  delete [] log_prefix;
}

/* ---------------------------------------------------------------------- */

void BondLinearBreakable::compute(int eflag, int vflag)
{
  double ebond = 0.0;
  if (eflag || vflag) ev_setup(eflag,vflag);
  else evflag = 0;

  double **x = atom->x;
  double **f = atom->f;
  double *radius = atom->radius;
  int **bondlist = neighbor->bondlist;
  double **history = neighbor->bondhistlist;  // history[n][0]: l0 of bond n
  const int nbondlist = neighbor->nbondlist;
  const int nlocal = atom->nlocal;
  const int newton_bond = force->newton_bond;

  for (int n = 0; n < nbondlist; n++) {
    const int type = bondlist[n][2];
    if (type <= 0) continue;  // broken earlier in this neighbour-list period
    const int i1 = bondlist[n][0];
    const int i2 = bondlist[n][1];

    const double delx = x[i1][0] - x[i2][0];
    const double dely = x[i1][1] - x[i2][1];
    const double delz = x[i1][2] - x[i2][2];
    const double r = sqrt(delx*delx + dely*dely + delz*delz);
    const double extension = r - history[n][0];

    const double ri = radius[i1], rj = radius[i2];
    const double rmin = ri < rj ? ri : rj;
    const double kA = k * M_PI * rmin * rmin;

    // Broken before it acts, as the paper's law reads; the pair's repulsion
    // applied this step then stands uncancelled.
    if (extension >= break_tension) {
      n_broken_tension += 1.0;
      log_break(i1,i2,"tension",extension,kA*extension);
      destroy_bond(n,i1,i2);
      continue;
    }
    if (-extension >= break_compression) {
      n_broken_compression += 1.0;
      log_break(i1,i2,"compression",extension,kA*extension);
      destroy_bond(n,i1,i2);
      continue;
    }

    const double fmag = kA*extension + contact->repulsion(ri,rj,r);
    const double fbond = r > 0.0 ? -fmag/r : 0.0;

    if (newton_bond || i1 < nlocal) {
      f[i1][0] += delx*fbond;
      f[i1][1] += dely*fbond;
      f[i1][2] += delz*fbond;
    }
    if (newton_bond || i2 < nlocal) {
      f[i2][0] -= delx*fbond;
      f[i2][1] -= dely*fbond;
      f[i2][2] -= delz*fbond;
    }
    if (eflag) ebond = 0.5*kA*extension*extension;
    if (evflag) ev_tally(i1,i2,nlocal,newton_bond,ebond,fbond,delx,dely,delz);
  }
}

// One line of demcross's break log (demcross/events.py) per broken bond, from the process that computed
// it (each bond is computed by one process: newton_bond on): the step, both atoms' tags, the mode, the
// midpoint of the two centres at the positions the test saw, the extension and the force kA*(l - l0)
// the bond would have applied. Only reads: the run's numbers are those of a run without the log.
void BondLinearBreakable::log_break(int i1, int i2, const char *mode, double extension, double force)
{
  if (break_log == NULL) return;
  double **x = atom->x;
  fprintf(break_log,"%ld %d %d %s %.17g %.17g %.17g %.17g %.17g\n",(long) update->ntimestep,
          atom->tag[i1],atom->tag[i2],mode,0.5*(x[i1][0] + x[i2][0]),0.5*(x[i1][1] + x[i2][1]),
          0.5*(x[i1][2] + x[i2][2]),extension,force);
}

void BondLinearBreakable::open_break_log()
{
  if (log_prefix == NULL || break_log != NULL) return;
  char name[4096];
  snprintf(name,sizeof(name),"%s.%d.txt",log_prefix,comm->me);
  break_log = fopen(name,"w");
  if (break_log == NULL) error->one(FLERR,"Bond style linear/breakable cannot open its break log");
  fprintf(break_log,"step i j mode x y z extension_m normal_force_N\n");
}

// For good: zeroed in this step's list and removed from the owning atom's bond table (the order of the
// others kept), which the next neighbour-list build reads. Removed, not left with type 0: LIGGGHTS'
// bond_all, used for a run that started with every bond intact, looks up both atoms of every entry and
// stops with "Bond atoms missing" once a broken pair has drifted beyond the ghost shell (direct tension
// under MPI did).
void BondLinearBreakable::destroy_bond(int n, int i1, int i2)
{
  neighbor->bondlist[n][2] = 0;
  int *tag = atom->tag;
  const int nlocal = atom->nlocal;
  if (i1 < nlocal) remove_bond_entry(i1,tag[i2]);
  if (i2 < nlocal) remove_bond_entry(i2,tag[i1]);
}

void BondLinearBreakable::remove_bond_entry(int i, int partner)
{
  int *num_bond = atom->num_bond;
  int **bond_atom = atom->bond_atom;
  int **bond_type = atom->bond_type;
  const int n_hist = atom->n_bondhist;
  for (int m = 0; m < num_bond[i]; m++) {
    if (bond_atom[i][m] != partner) continue;
    for (int k = m; k < num_bond[i] - 1; k++) {
      bond_atom[i][k] = bond_atom[i][k + 1];
      bond_type[i][k] = bond_type[i][k + 1];
      for (int h = 0; h < n_hist; h++) atom->bond_hist[i][k][h] = atom->bond_hist[i][k + 1][h];
    }
    num_bond[i]--;
    return;
  }
}

/* ---------------------------------------------------------------------- */

void BondLinearBreakable::allocate()
{
  allocated = 1;
  const int n = atom->nbondtypes;
  memory->create(setflag,n+1,"bond:setflag");
  for (int i = 1; i <= n; i++) setflag[i] = 0;
}

static double break_distance(LAMMPS_NS::Force *force, LAMMPS_NS::Error *error, const char *word)
{
  if (strcmp(word,"none") == 0) return INFINITY;
  const double d = force->numeric(FLERR,word);
  if (!(d > 0.0)) error->all(FLERR,"Illegal bond_style command");
  return d;
}

void BondLinearBreakable::settings(int narg, char **arg)
{
  if (narg != 3 && !(narg == 5 && strcmp(arg[3],"log") == 0)) error->all(FLERR,"Illegal bond_style command");
  k = force->numeric(FLERR,arg[0]);
  if (k < 0.0) error->all(FLERR,"Illegal bond_style command");
  break_tension = break_distance(force,error,arg[1]);
  break_compression = break_distance(force,error,arg[2]);
  if (narg == 5) {
    delete [] log_prefix;
    log_prefix = new char[strlen(arg[4]) + 1];
    strcpy(log_prefix,arg[4]);
  }
}

// A type has no coefficient: every number of the law is the style's, l0 is per bond.
void BondLinearBreakable::coeff(int narg, char **arg)
{
  if (narg != 1) error->all(FLERR,"Incorrect args for bond coefficients");
  if (!allocated) allocate();
  int ilo,ihi;
  force->bounds(arg[0],atom->nbondtypes,ilo,ihi);
  int count = 0;
  for (int i = ilo; i <= ihi; i++) {
    setflag[i] = 1;
    count++;
  }
  if (count == 0) error->all(FLERR,"Incorrect args for bond coefficients");
}

void BondLinearBreakable::init_style()
{
  contact = (PairLinearArea *) force->pair_match("linear/area",1);
  if (contact == NULL)
    error->all(FLERR,"Bond style linear/breakable requires pair style linear/area");
  if (!force->newton_bond)
    error->all(FLERR,"Bond style linear/breakable requires newton_bond on");
  if (!atom->radius_flag)
    error->all(FLERR,"Bond style linear/breakable requires atom attribute radius");
  rest_lengths = (FixBondRestLengths *) modify->find_fix_style("bond/rest_lengths",0);
  if (rest_lengths == NULL || (atom->bond_hist == NULL && atom->nbonds > 0))
    error->all(FLERR,"Bond style linear/breakable requires fix bond/rest_lengths (the rest length of each bond)");
  open_break_log();
}

double BondLinearBreakable::equilibrium_distance(int)
{
  return rest_lengths ? rest_lengths->longest() : 0.0;
}

// The rest lengths live with the atoms (fix bond/rest_lengths), which a restart file does not carry.
void BondLinearBreakable::write_restart(FILE *fp)
{
  fwrite(&k,sizeof(double),1,fp);
  fwrite(&break_tension,sizeof(double),1,fp);
  fwrite(&break_compression,sizeof(double),1,fp);
}

void BondLinearBreakable::read_restart(FILE *)
{
  error->all(FLERR,"Bond style linear/breakable cannot restart: the rest lengths are not in restart files");
}

// l0 of the bond between atoms i and j, from the bond table of the atom that holds it.
double BondLinearBreakable::rest_length(int i, int j)
{
  for (int pass = 0; pass < 2; pass++) {
    const int a = pass ? j : i, b = pass ? i : j;
    if (a < 0 || a >= atom->nlocal) continue;
    for (int m = 0; m < atom->num_bond[a]; m++)
      if (atom->bond_atom[a][m] == atom->tag[b]) return atom->bond_hist[a][m][0];
  }
  error->one(FLERR,"Bond style linear/breakable: no bond between the two atoms on this process");
  return 0.0;
}

double BondLinearBreakable::single(int, double rsq, int i, int j, double &fforce)
{
  const double r = sqrt(rsq);
  const double extension = r - rest_length(i,j);
  const double ri = atom->radius[i], rj = atom->radius[j];
  const double rmin = ri < rj ? ri : rj;
  const double kA = k * M_PI * rmin * rmin;
  fforce = r > 0.0 ? -kA*extension/r : 0.0;
  return 0.5*kA*extension*extension;
}
