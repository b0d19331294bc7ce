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
#include "fix_platens.h"
#include "atom.h"
#include "force.h"
#include "update.h"
#include "error.h"

using namespace LAMMPS_NS;
using namespace FixConst;

/* ---------------------------------------------------------------------- */

FixPlatens::FixPlatens(LAMMPS *lmp, int narg, char **arg) : Fix(lmp, narg, arg)
{
  if (narg != 11) error->all(FLERR,"Illegal fix platens command");
  if (strcmp(arg[3],"bottom") != 0 || strcmp(arg[5],"top") != 0 ||
      strcmp(arg[7],"stiffness") != 0)
    error->all(FLERR,"Illegal fix platens command");
  bottom_z0 = force->numeric(FLERR,arg[4]);
  top_z0 = force->numeric(FLERR,arg[6]);
  wall_stiffness = force->numeric(FLERR,arg[8]);
  if (strcmp(arg[9],"accelerate") == 0) accelerate = true;
  else if (strcmp(arg[9],"velocity") == 0) accelerate = false;
  else error->all(FLERR,"Illegal fix platens command");
  rate = force->numeric(FLERR,arg[10]);
  if (top_z0 <= bottom_z0 || wall_stiffness < 0.0)
    error->all(FLERR,"Illegal fix platens command");
  if (!atom->radius_flag)
    error->all(FLERR,"Fix platens requires atom attribute radius");

  vector_flag = 1;
  size_vector = 4;
  global_freq = 1;
  extvector = 0;

  local_forces[0] = local_forces[1] = 0.0;
  total_forces[0] = total_forces[1] = 0.0;
  forces_summed = false;
}

int FixPlatens::setmask()
{
  int mask = 0;
  mask |= POST_FORCE;
  return mask;
}

void FixPlatens::setup(int vflag)
{
  post_force(vflag);
}

// Positions are already at this step's time when forces are computed.
double FixPlatens::travel() const
{
  const double t = update->ntimestep * update->dt;
  return accelerate ? 0.5*rate*t*t : rate*t;
}

void FixPlatens::post_force(int)
{
  double **x = atom->x;
  double **f = atom->f;
  double *radius = atom->radius;
  int *mask = atom->mask;
  const int nlocal = atom->nlocal;

  const double s = travel();
  const double zb = bottom_z0 + s;
  const double zt = top_z0 - s;
  double bottom = 0.0, top = 0.0;

  for (int i = 0; i < nlocal; i++) {
    if (!(mask[i] & groupbit)) continue;
    const double r = radius[i];
    const double kA = wall_stiffness * M_PI * r * r;
    const double pen_bottom = r - (x[i][2] - zb);
    if (pen_bottom > 0.0) {
      const double fz = kA * pen_bottom;
      f[i][2] += fz;
      bottom += fz;
    }
    const double pen_top = r - (zt - x[i][2]);
    if (pen_top > 0.0) {
      const double fz = kA * pen_top;
      f[i][2] -= fz;
      top += fz;
    }
  }
  local_forces[0] = bottom;
  local_forces[1] = top;
  forces_summed = false;
}

double FixPlatens::compute_vector(int n)
{
  if (n < 2) {
    if (!forces_summed) {
      MPI_Allreduce(local_forces,total_forces,2,MPI_DOUBLE,MPI_SUM,world);
      forces_summed = true;
    }
    return total_forces[n];
  }
  const double s = travel();
  if (n == 2) return bottom_z0 + s;
  return top_z0 - s;
}
