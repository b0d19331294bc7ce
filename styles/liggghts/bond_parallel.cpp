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
#include <string.h>
#include "bond_parallel.h"
#include "contact_kinematics.h"
#include "contact_lanes.h"
#include "fix_bond_rest_lengths.h"
#include "atom.h"
#include "comm.h"
#include "force.h"
#include "modify.h"
#include "neighbor.h"
#include "update.h"
#include "memory.h"
#include "error.h"

using namespace LAMMPS_NS;

/* ---------------------------------------------------------------------- */

BondParallel::BondParallel(LAMMPS *lmp) : Bond(lmp)
{
  k_n = k_s = 0.0;
  radius_ratio = 1.0;
  tensile = cohesion = INFINITY;
  tan_phi = 0.0;
  n_broken_tension = n_broken_shear = 0.0;
  rest_lengths = NULL;
  log_prefix = NULL;
  break_log = NULL;
  n_granhistory(HISTORY);
}

BondParallel::~BondParallel()
{
  if (allocated) memory->destroy(setflag);
  if (break_log) fclose(break_log);
  delete [] log_prefix;
}

/* ---------------------------------------------------------------------- */

// The bond list of a build lists every bond of every owned atom, atom by atom, in table order (bond_all,
// newton_bond on): its n-th entry is the slot'th bond of its atom. The entry's section constants are set
// here too: the radii do not change, so they are computed once per list, not once per step.
void BondParallel::map_list()
{
  const int nbondlist = neighbor->nbondlist;
  int **bondlist = neighbor->bondlist;
  double *radius = atom->radius;
  slot_of.resize(nbondlist);
  section_of.resize(nbondlist);
  int n = 0;
  for (int i = 0; i < atom->nlocal; i++)
    for (int m = 0; m < atom->num_bond[i]; m++, n++) {
      if (n >= nbondlist || bondlist[n][0] != i)
        error->one(FLERR,"Bond style parallel: the bond list is not the atoms' bond tables in order");
      slot_of[n] = m;
      const int j = bondlist[n][1];
      const double rmin = radius[i] < radius[j] ? radius[i] : radius[j];
      const double R = radius_ratio * rmin;
      const double A = M_PI * (R * R);
      const double I = 0.25 * M_PI * pow(R,4.0);
      const double J = 2.0 * I;
      Section &s = section_of[n];
      s.kn_area = k_n * A;
      s.ks_area = k_s * A;
      s.ks_polar = k_s * J;
      s.kn_second = k_n * I;
      s.inv_area = 1.0 / A;
      s.r_over_second = R / I;
      s.r_over_polar = R / J;
    }
  if (n != nbondlist) error->one(FLERR,"Bond style parallel: the bond list is not the atoms' bond tables in order");
}

// WIDTH bonds side by side (contact_lanes.h): the law's step of docs/laws.md for all of them at once, in the
// same operations in the same order as one bond at a time, so that every lane has the bits a scalar loop
// gives.
namespace {

using namespace lanes;

// Where WIDTH bonds find their inputs, lane by lane: pointers into LIGGGHTS' arrays (atoms i, j; the
// bond's history and section). Read in step_bonds, so that each vector is put together in registers.
struct BondSources {
  const double *xi[WIDTH], *xj[WIDTH], *vi[WIDTH], *vj[WIDTH], *wi[WIDTH], *wj[WIDTH], *ri[WIDTH], *rj[WIDTH];
  const double *history[WIDTH];
  const BondParallel::Section *section[WIDTH];
};

struct BlockOut {
  Lanes n[3], fn, twist, shear[3], bend[3];                 // the new history
  Lanes force[3], mi[3], mj[3];                             // on j (force), the moments on i and j
  Mask tension, shear_break, degenerate;                    // breaks (tension first), r = 0
};

#define GATHER_SECTION(src, member) \
  Lanes{src.section[0]->member, src.section[1]->member, src.section[2]->member, src.section[3]->member}

// docs/laws.md 3a for WIDTH bonds; `increment` false: a run's set-up step (no increment, docs/laws.md).
__attribute__((target_clones("avx2","default")))
void step_bonds(const BondSources &src, bool increment, double dt, double tensile, double cohesion, double tan_phi,
                BlockOut &out)
{
  using BP = BondParallel;
  const Lanes zero = splat(0.0);
  Lanes d[3], vi[3], vj[3], wi[3], wj[3], shear[3], bend[3], n_old[3];
  for (int q = 0; q < 3; q++) {
    d[q] = gather(src.xj,q) - gather(src.xi,q);
    vi[q] = gather(src.vi,q);
    vj[q] = gather(src.vj,q);
    wi[q] = gather(src.wi,q);
    wj[q] = gather(src.wj,q);
    shear[q] = gather(src.history,BP::SHEAR+q);
    bend[q] = gather(src.history,BP::BEND+q);
    n_old[q] = gather(src.history,BP::NORMAL+q);
  }
  const Lanes ri = gather(src.ri,0), rj = gather(src.rj,0);
  Lanes fn = gather(src.history,BP::NORMAL_FORCE), twist = gather(src.history,BP::TWIST);

  const Lanes r2 = dot(d,d);
  out.degenerate = r2 == zero;
  PairGeometries c;
  c.set(d,r2,ri,rj);
  const Lanes *n = c.n;
  for (int q = 0; q < 3; q++) out.n[q] = n[q];

  if (increment) {
    const Lanes vdt = splat(dt);
    PlaneFollowers plane;
    plane.set(n_old,n,c.twirl_angle(wi,wj,dt));
    plane.apply(shear);
    plane.apply(bend);
    Lanes u[3];
    c.slip_velocity(vi,vj,wi,wj,u);
    const Lanes du_n = dot(u,n) * vdt;
    Lanes dtheta[3];
    for (int q = 0; q < 3; q++) dtheta[q] = (wj[q] - wi[q]) * vdt;
    const Lanes dtheta_t = dot(dtheta,n);
    fn += GATHER_SECTION(src,kn_area) * du_n;
    const Lanes ks_area = GATHER_SECTION(src,ks_area), kn_second = GATHER_SECTION(src,kn_second);
    for (int q = 0; q < 3; q++) {
      const Lanes du_s = u[q] * vdt - du_n * n[q];
      shear[q] -= ks_area * du_s;
      bend[q] -= kn_second * (dtheta[q] - dtheta_t * n[q]);
    }
    twist -= GATHER_SECTION(src,ks_polar) * dtheta_t;
  }
  out.fn = fn;
  out.twist = twist;
  for (int q = 0; q < 3; q++) {
    out.shear[q] = shear[q];
    out.bend[q] = bend[q];
  }

  // Both stresses every step, also for a strength "none" (never exceeded): the cost a break test has.
  const Lanes inv_area = GATHER_SECTION(src,inv_area);
  const Lanes sigma_n = fn * inv_area;  // tension positive
  const Lanes sigma = sigma_n + root(dot(bend,bend)) * GATHER_SECTION(src,r_over_second);
  out.tension = sigma > splat(tensile);
  const Lanes twist_size = twist < zero ? -twist : twist;
  const Lanes tau = root(dot(shear,shear)) * inv_area + twist_size * GATHER_SECTION(src,r_over_polar);
  out.shear_break = ~out.tension & (tau > splat(cohesion) - sigma_n * splat(tan_phi));

  // on j: the normal force (toward i when stretched) and the shear force at x_c, the moments
  Lanes M[3];
  for (int q = 0; q < 3; q++) {
    M[q] = twist * n[q] + bend[q];
    out.force[q] = shear[q] - fn * n[q];
  }
  c.moments(shear,M,out.mi,out.mj);
}

}

void BondParallel::compute(int eflag, int vflag)
{
  if (eflag || vflag) ev_setup(eflag,vflag);
  else evflag = 0;

  if (neighbor->ago == 0) map_list();
  // LIGGGHTS recomputes the forces of a run's first step in its set-up: no increment then (docs/laws.md).
  const bool increment = !update->setupflag;
  int **bondlist = neighbor->bondlist;
  const int nbondlist = neighbor->nbondlist;

  int block[WIDTH];
  int filled = 0;
  for (int n = 0; n < nbondlist; n++) {
    if (bondlist[n][2] <= 0) continue;  // broken earlier in this neighbour-list period
    block[filled++] = n;
    if (filled == WIDTH) {
      step_block(block,filled,increment);
      filled = 0;
    }
  }
  if (filled > 0) step_block(block,filled,increment);
}

// Bonds block[0..count) of the list, in list order: their inputs gathered, stepped side by side, and their
// history, breaks and loads written back one by one in that order, so that every atom's force and torque
// add up in the order of a scalar loop. A break moves its atom's later bonds down one slot (destroy_bond):
// a later bond of the block writes to its slot of then, having read its history before.
void BondParallel::step_block(const int *block, int count, bool increment)
{
  double **x = atom->x;
  double **v = atom->v;
  double **omega = atom->omega;
  double **f = atom->f;
  double **torque = atom->torque;
  double *radius = atom->radius;
  double ***bond_hist = atom->bond_hist;
  int **bondlist = neighbor->bondlist;

  BondSources src;
  for (int l = 0; l < WIDTH; l++) {
    const int n = block[l < count ? l : 0];  // lanes past count repeat the first bond; nothing is written
    const int i = bondlist[n][0];             // the bond's first atom (its owner), i of the law's pair i, j
    const int j = bondlist[n][1];
    src.xi[l] = x[i];
    src.xj[l] = x[j];
    src.vi[l] = v[i];
    src.vj[l] = v[j];
    src.wi[l] = omega[i];
    src.wj[l] = omega[j];
    src.ri[l] = radius + i;
    src.rj[l] = radius + j;
    src.history[l] = bond_hist[i][slot_of[n]];
    src.section[l] = &section_of[n];
  }
  BlockOut out;
  step_bonds(src,increment,update->dt,tensile,cohesion,tan_phi,out);

  for (int l = 0; l < count; l++) {
    if (out.degenerate[l]) error->one(FLERR,"Bond style parallel: two bonded spheres share their centre");
    const int n = block[l];
    const int i = bondlist[n][0];
    const int j = bondlist[n][1];
    double *h = bond_hist[i][slot_of[n]];
    // stored before the break test: a broken bond's history goes with it
    double shear[3], bend[3];
    h[NORMAL_FORCE] = out.fn[l];
    h[TWIST] = out.twist[l];
    for (int q = 0; q < 3; q++) {
      h[SHEAR+q] = shear[q] = out.shear[q][l];
      h[BEND+q] = bend[q] = out.bend[q][l];
      h[NORMAL+q] = out.n[q][l];
    }
    if (out.tension[l]) {
      break_bond(n,i,j,"tension",out.fn[l],shear,out.twist[l],bend,section_of[n]);
      n_broken_tension += 1.0;
      continue;
    }
    if (out.shear_break[l]) {
      break_bond(n,i,j,"shear",out.fn[l],shear,out.twist[l],bend,section_of[n]);
      n_broken_shear += 1.0;
      continue;
    }
    double *fi = f[i], *fj = f[j], *ti = torque[i], *tj = torque[j];
    for (int q = 0; q < 3; q++) {
      fj[q] += out.force[q][l];
      fi[q] -= out.force[q][l];
      tj[q] += out.mj[q][l];
      ti[q] += out.mi[q][l];
    }
  }
}

// A bond that breaks: logged with both stresses, then destroyed.
void BondParallel::break_bond(int n, int i, int j, const char *mode, double fn, const double *shear, double twist,
                              const double *bend, const Section &s)
{
  const double shear_size = sqrt(dot3(shear,shear));
  const double sigma = fn * s.inv_area + sqrt(dot3(bend,bend)) * s.r_over_second;
  const double tau = shear_size * s.inv_area + fabs(twist) * s.r_over_polar;
  log_break(i,j,mode,fn,shear_size,sigma,tau);
  destroy_bond(n,i,j);
}

// For good: zeroed in this step's list and removed from the owning atom's table (the others keep their
// order and history; the slots of that atom's later entries in this list move down by one), as
// linear/breakable does, so that no broken bond is left for LIGGGHTS' bond_all to look up.
void BondParallel::destroy_bond(int n, int i1, int)
{
  int **bondlist = neighbor->bondlist;
  bondlist[n][2] = 0;
  const int m = slot_of[n];
  int *num_bond = atom->num_bond;
  int **bond_atom = atom->bond_atom;
  int **bond_type = atom->bond_type;
  double ***hist = atom->bond_hist;
  for (int k = m; k < num_bond[i1] - 1; k++) {
    bond_atom[i1][k] = bond_atom[i1][k + 1];
    bond_type[i1][k] = bond_type[i1][k + 1];
    for (int v = 0; v < HISTORY; v++) hist[i1][k][v] = hist[i1][k + 1][v];
  }
  num_bond[i1]--;
  for (int q = n + 1; q < neighbor->nbondlist && bondlist[q][0] == i1; q++) slot_of[q]--;
}

// One line of demcross's break log (demcross/events.py) per broken bond, from the process that computed it
// (newton_bond on: one process per bond). Only reads: the run's numbers are those of a run without the log.
void BondParallel::log_break(int i, int j, const char *mode, double normal_force, double shear_force,
                             double sigma, double tau)
{
  if (break_log == NULL) return;
  double **x = atom->x;
  fprintf(break_log,"%ld %d %d %s %.17g %.17g %.17g %.17g %.17g %.17g %.17g\n",(long) update->ntimestep,
          atom->tag[i],atom->tag[j],mode,0.5*(x[i][0] + x[j][0]),0.5*(x[i][1] + x[j][1]),
          0.5*(x[i][2] + x[j][2]),normal_force,shear_force,sigma,tau);
}

void BondParallel::open_break_log()
{
  if (log_prefix == NULL || break_log != NULL) return;
  char name[4096];
  snprintf(name,sizeof(name),"%s.%d.txt",log_prefix,comm->me);
  break_log = fopen(name,"w");
  if (break_log == NULL) error->one(FLERR,"Bond style parallel cannot open its break log");
  fprintf(break_log,"step i j mode x y z normal_force_N shear_force_N normal_stress_Pa shear_stress_Pa\n");
}

/* ---------------------------------------------------------------------- */

void BondParallel::allocate()
{
  allocated = 1;
  const int n = atom->nbondtypes;
  memory->create(setflag,n+1,"bond:setflag");
  for (int i = 1; i <= n; i++) setflag[i] = 0;
}

static double strength(LAMMPS_NS::Force *force, LAMMPS_NS::Error *error, const char *word)
{
  if (strcmp(word,"none") == 0) return INFINITY;
  const double s = force->numeric(FLERR,word);
  if (!(s > 0.0)) error->all(FLERR,"Illegal bond_style command");
  return s;
}

void BondParallel::settings(int narg, char **arg)
{
  if (narg != 6 && !(narg == 8 && strcmp(arg[6],"log") == 0)) error->all(FLERR,"Illegal bond_style command");
  if (narg == 8) {
    delete [] log_prefix;
    log_prefix = new char[strlen(arg[7]) + 1];
    strcpy(log_prefix,arg[7]);
  }
  k_n = force->numeric(FLERR,arg[0]);
  k_s = force->numeric(FLERR,arg[1]);
  radius_ratio = force->numeric(FLERR,arg[2]);
  tensile = strength(force,error,arg[3]);
  cohesion = strength(force,error,arg[4]);
  tan_phi = force->numeric(FLERR,arg[5]);
  if (k_n < 0.0 || k_s < 0.0 || !(radius_ratio > 0.0) || tan_phi < 0.0)
    error->all(FLERR,"Illegal bond_style command");
}

void BondParallel::coeff(int narg, char **arg)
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

void BondParallel::init_style()
{
  if (!force->newton_bond) error->all(FLERR,"Bond style parallel requires newton_bond on");
  if (!atom->sphere_flag || !comm->ghost_velocity)
    error->all(FLERR,"Bond style parallel requires atom style sphere and ghost velocities (communicate single vel yes)");
  rest_lengths = (FixBondRestLengths *) modify->find_fix_style("bond/rest_lengths",0);
  if (rest_lengths == NULL || (atom->bond_hist == NULL && atom->nbonds > 0))
    error->all(FLERR,"Bond style parallel requires fix bond/rest_lengths (the bond history)");
  open_break_log();
}

double BondParallel::equilibrium_distance(int)
{
  return rest_lengths ? rest_lengths->longest() : 0.0;
}

void BondParallel::write_restart(FILE *fp)
{
  fwrite(&k_n,sizeof(double),1,fp);
}

void BondParallel::read_restart(FILE *)
{
  error->all(FLERR,"Bond style parallel cannot restart: its history is not in restart files");
}

double BondParallel::single(int, double, int, int, double &fforce)
{
  fforce = 0.0;
  return 0.0;
}
