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
#include "pair_linear_friction.h"
#include "fix_pair_history.h"
#include "contact_kinematics.h"
#include "contact_lanes.h"
#include "atom.h"
#include "comm.h"
#include "force.h"
#include "modify.h"
#include "neighbor.h"
#include "neigh_list.h"
#include "neigh_request.h"
#include "update.h"
#include "memory.h"
#include "error.h"

using namespace LAMMPS_NS;

/* ---------------------------------------------------------------------- */

PairLinearFriction::PairLinearFriction(LAMMPS *lmp) : Pair(lmp)
{
  k_n = k_s = mu = 0.0;
  max_radius = 0.0;
  history = NULL;
}

PairLinearFriction::~PairLinearFriction()
{
  if (allocated) {
    memory->destroy(setflag);
    memory->destroy(cutsq);
  }
}

/* ---------------------------------------------------------------------- */

// WIDTH touching pairs side by side (contact_lanes.h): the contact's step of docs/laws.md for all of them at
// once, in the same operations in the same order as one pair at a time, so that every lane has the bits a
// scalar loop gives.
namespace {

using namespace lanes;

// Where WIDTH pairs find their inputs, lane by lane: pointers into LIGGGHTS' arrays and the pairs' history
struct PairSources {
  const double *xi[WIDTH], *xj[WIDTH], *vi[WIDTH], *vj[WIDTH], *wi[WIDTH], *wj[WIDTH], *ri[WIDTH], *rj[WIDTH];
  const double *history[WIDTH];
};

struct PairOut {
  Lanes n[3], shear[3];                  // the new history
  Lanes force[3], mi[3], mj[3];          // on j (force), the moments on i and j
  Lanes fn, gap, r;
  Mask touching;                         // gap < 0; the other lanes' numbers are not the law's
};

// `increment` false: a run's set-up step (no increment, docs/laws.md)
__attribute__((target_clones("avx2","default")))
void step_contacts(const PairSources &src, bool increment, double dt, double k_n, double k_s, double mu, PairOut &out)
{
  Lanes d[3], vi[3], vj[3], wi[3], wj[3], shear[3], n_old[3];
  for (int q = 0; q < 3; q++) {
    d[q] = gather(src.xj,q) - gather(src.xi,q);
    vi[q] = gather(src.vi,q);
    vj[q] = gather(src.vj,q);
    wi[q] = gather(src.wi,q);
    wj[q] = gather(src.wj,q);
    shear[q] = gather(src.history,q);      // the shear force on j (3), the normal it belongs to (3)
    n_old[q] = gather(src.history,3+q);
  }
  const Lanes ri = gather(src.ri,0), rj = gather(src.rj,0);
  PairGeometries c;
  c.set(d,dot(d,d),ri,rj);
  out.touching = c.gap < splat(0.0);
  const Lanes *n = c.n;
  const Lanes rmin = ri < rj ? ri : rj;
  const Lanes area = splat(M_PI) * (rmin * rmin);
  const Lanes fn = splat(k_n) * area * -c.gap;  // pushing j away from i

  // A contact that begins has no history (zero force, zero normal): it starts from this step's shear.
  if (increment) {
    PlaneFollowers plane;
    plane.set(n_old,n,c.twirl_angle(wi,wj,dt));
    plane.apply(shear);
    Lanes u[3];
    c.slip_velocity(vi,vj,wi,wj,u);
    const Lanes vdt = splat(dt);
    const Lanes du_n = dot(u,n) * vdt;
    const Lanes kA = splat(k_s) * area;
    for (int q = 0; q < 3; q++) shear[q] -= kA * (u[q] * vdt - du_n * n[q]);
    // contact_kinematics.h's slip
    const Lanes limit = splat(mu) * fn;
    const Lanes size2 = dot(shear,shear);
    const Lanes size = root(size2);
    const Mask slips = (size2 > limit * limit) & (size > limit);
    const Lanes scale = limit / size;
    for (int q = 0; q < 3; q++) shear[q] = slips ? shear[q] * scale : shear[q];
  }
  const Lanes M[3] = {splat(0.0), splat(0.0), splat(0.0)};
  c.moments(shear,M,out.mi,out.mj);
  for (int q = 0; q < 3; q++) {
    out.n[q] = n[q];
    out.shear[q] = shear[q];
    out.force[q] = fn * n[q] + shear[q];
  }
  out.fn = fn;
  out.gap = c.gap;
  out.r = c.r;
}

}

void PairLinearFriction::compute(int eflag, int vflag)
{
  if (eflag || vflag) ev_setup(eflag,vflag);
  else evflag = vflag_fdotr = 0;

  // A new list: its pairs get their history from the atoms' stores.
  if (neighbor->ago == 0) history->map_to_list(list,HISTORY);
  // LIGGGHTS recomputes the forces of a run's first step in its set-up: no increment then (docs/laws.md).
  const bool increment = !update->setupflag;

  double **x = atom->x;
  double *radius = atom->radius;

  const int inum = list->inum;
  int *ilist = list->ilist;
  int *numneigh = list->numneigh;
  int **firstneigh = list->firstneigh;

  PairBlock block;
  block.count = 0;
  for (int ii = 0; ii < inum; ii++) {
    const int i = ilist[ii];
    const double ri = radius[i];
    int *jlist = firstneigh[i];
    const int jnum = numneigh[i];

    for (int jj = 0; jj < jnum; jj++) {
      const int j = jlist[jj] & NEIGHMASK;
      const double rj = radius[j];

      // most listed pairs are apart: that is told from the squared distance alone
      const double d[3] = {x[j][0]-x[i][0], x[j][1]-x[i][1], x[j][2]-x[i][2]};
      const double r2 = dot3(d,d);
      const double reach = ri + rj;
      if (r2 >= reach * reach || r2 == 0.0) {
        part(i,jj);
        continue;
      }
      block.i[block.count] = i;
      block.jj[block.count] = jj;
      block.j[block.count] = j;
      if (++block.count == BLOCK) {
        step_block(block,increment);
        block.count = 0;
      }
    }
  }
  if (block.count > 0) step_block(block,increment);

  if (vflag_fdotr) virial_fdotr_compute();
}

// A pair apart: its history, if it had any, goes.
void PairLinearFriction::part(int i, int jj)
{
  int &touching = history->touching(i,jj);
  if (touching) {
    double *h = history->values(i,jj);
    for (int k = 0; k < HISTORY; k++) h[k] = 0.0;
    touching = 0;
  }
}

// The pairs of a block, in list order: stepped side by side, then their history and loads written back one
// by one in that order, so that every atom's force and torque add up in the order of a scalar loop.
void PairLinearFriction::step_block(const PairBlock &block, bool increment)
{
  static_assert(BLOCK == lanes::WIDTH, "a block of pairs is one set of lanes");
  double **x = atom->x;
  double **v = atom->v;
  double **omega = atom->omega;
  double **f = atom->f;
  double **torque = atom->torque;
  double *radius = atom->radius;
  const int nlocal = atom->nlocal;

  PairSources src;
  for (int l = 0; l < BLOCK; l++) {
    const int m = l < block.count ? l : 0;  // lanes past count repeat the first pair; nothing is written
    const int i = block.i[m], j = block.j[m];
    src.xi[l] = x[i];
    src.xj[l] = x[j];
    src.vi[l] = v[i];
    src.vj[l] = v[j];
    src.wi[l] = omega[i];
    src.wj[l] = omega[j];
    src.ri[l] = radius + i;
    src.rj[l] = radius + j;
    src.history[l] = history->values(i,block.jj[m]);
  }
  PairOut out;
  step_contacts(src,increment,update->dt,k_n,k_s,mu,out);

  for (int l = 0; l < block.count; l++) {
    const int i = block.i[l], jj = block.jj[l], j = block.j[l];
    if (!out.touching[l]) {
      part(i,jj);
      continue;
    }
    double *h = history->values(i,jj);
    for (int k = 0; k < 3; k++) {
      h[k] = out.shear[k][l];
      h[3 + k] = out.n[k][l];
    }
    history->touching(i,jj) = 1;

    double *fi = f[i], *ti = torque[i];
    for (int k = 0; k < 3; k++) {
      fi[k] -= out.force[k][l];
      ti[k] += out.mi[k][l];
    }
    if (j < nlocal) {
      double *fj = f[j], *tj = torque[j];
      for (int k = 0; k < 3; k++) {
        fj[k] += out.force[k][l];
        tj[k] += out.mj[k][l];
      }
    }
    if (evflag) {
      const double fn = out.fn[l], gap = out.gap[l];
      ev_tally(i,j,nlocal,0,-0.5 * fn * gap,0.0,fn / out.r[l],x[i][0]-x[j][0],x[i][1]-x[j][1],x[i][2]-x[j][2]);
    }
  }
}

/* ---------------------------------------------------------------------- */

void PairLinearFriction::allocate()
{
  allocated = 1;
  const int n = atom->ntypes;
  memory->create(setflag,n+1,n+1,"pair:setflag");
  memory->create(cutsq,n+1,n+1,"pair:cutsq");
  for (int i = 1; i <= n; i++)
    for (int j = i; j <= n; j++) setflag[i][j] = 0;
}

void PairLinearFriction::settings(int narg, char **arg)
{
  if (narg != 3) error->all(FLERR,"Illegal pair_style command");
  k_n = force->numeric(FLERR,arg[0]);
  k_s = force->numeric(FLERR,arg[1]);
  mu = force->numeric(FLERR,arg[2]);
  if (k_n < 0.0 || k_s < 0.0 || mu < 0.0) error->all(FLERR,"Illegal pair_style command");
}

void PairLinearFriction::coeff(int narg, char **arg)
{
  if (narg != 2) error->all(FLERR,"Incorrect args for pair coefficients");
  if (!allocated) allocate();
  int ilo,ihi,jlo,jhi;
  force->bounds(arg[0],atom->ntypes,ilo,ihi);
  force->bounds(arg[1],atom->ntypes,jlo,jhi);
  int count = 0;
  for (int i = ilo; i <= ihi; i++)
    for (int j = (jlo > i ? jlo : i); j <= jhi; j++) {
      setflag[i][j] = 1;
      count++;
    }
  if (count == 0) error->all(FLERR,"Incorrect args for pair coefficients");
}

void PairLinearFriction::init_style()
{
  if (!atom->sphere_flag)
    error->all(FLERR,"Pair style linear/friction requires atom style sphere");
  if (force->newton_pair)
    error->all(FLERR,"Pair style linear/friction requires newton pair off");
  if (!comm->ghost_velocity)
    error->all(FLERR,"Pair style linear/friction requires ghost velocities (communicate single vel yes)");
  history = (FixPairHistory *) modify->find_fix_style("pair/history",0);
  if (history == NULL) error->all(FLERR,"Pair style linear/friction requires fix pair/history");

  // A granular (size) list: the pairs within ri+rj+skin; it ignores special_bonds, so bonded pairs are
  // listed too and their contact acts as any other's.
  const int irequest = neighbor->request(this);
  neighbor->requests[irequest]->half = 0;
  neighbor->requests[irequest]->gran = 1;

  double local_max = 0.0;
  for (int i = 0; i < atom->nlocal; i++)
    if (atom->radius[i] > local_max) local_max = atom->radius[i];
  MPI_Allreduce(&local_max,&max_radius,1,MPI_DOUBLE,MPI_MAX,world);
}

double PairLinearFriction::init_one(int i, int j)
{
  setflag[j][i] = setflag[i][j] = 1;
  return 2.0*max_radius;
}
