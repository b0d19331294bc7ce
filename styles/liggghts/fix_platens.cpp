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
#include <cstdio>
#include <cstdlib>
#include <string.h>
#include "fix_platens.h"
#include "atom.h"
#include "comm.h"
#include "force.h"
#include "update.h"
#include "error.h"

using namespace LAMMPS_NS;
using namespace FixConst;

/* ---------------------------------------------------------------------- */

FixPlatens::FixPlatens(LAMMPS *lmp, int narg, char **arg) : Fix(lmp, narg, arg)
{
  if (narg != 7) error->all(FLERR,"Illegal fix platens command");
  if (strcmp(arg[3],"path") != 0 || strcmp(arg[5],"stiffness") != 0)
    error->all(FLERR,"Illegal fix platens command");
  wall_stiffness = force->numeric(FLERR,arg[6]);
  if (wall_stiffness < 0.0) error->all(FLERR,"Illegal fix platens command");
  if (!atom->radius_flag)
    error->all(FLERR,"Fix platens requires atom attribute radius");
  read_path(arg[4]);

  vector_flag = 1;
  size_vector = 4;
  global_freq = 1;
  extvector = 0;

  local_forces[0] = local_forces[1] = 0.0;
  total_forces[0] = total_forces[1] = 0.0;
  forces_summed = false;
}

// One row "step,bottom_z,top_z": true when it parses and its step is `expected`.
static bool parse_row(const char *line, long expected, double &zb, double &zt)
{
  char *end;
  const long step = strtol(line,&end,10);
  if (end == line || *end != ',' || step != expected) return false;
  const char *next = end + 1;
  zb = strtod(next,&end);
  if (end == next || *end != ',') return false;
  next = end + 1;
  zt = strtod(next,&end);
  return end != next;
}

// The platen path file (demcross.law.platen_travel, written by demcross as for the other engines):
// a header line, then "step,bottom_z,top_z" for steps 0, 1, 2, ... in order. Rank 0 reads it, every
// rank gets the same numbers (strtod of 17 significant digits: the values demcross computed).
void FixPlatens::read_path(const char *file)
{
  int count = 0;
  char message[512];
  message[0] = '\0';
  if (comm->me == 0) {
    FILE *fp = fopen(file,"r");
    if (fp == NULL) snprintf(message,sizeof(message),"Fix platens cannot open platen path file %s",file);
    else {
      char line[256];
      if (fgets(line,sizeof(line),fp) == NULL)
        snprintf(message,sizeof(message),"Fix platens: platen path file %s is empty",file);
      double zb, zt;
      while (message[0] == '\0' && fgets(line,sizeof(line),fp) != NULL) {
        if (!parse_row(line,count,zb,zt)) {
          snprintf(message,sizeof(message),"Fix platens: platen path file %s row %d is not "
                   "'%d,bottom_z,top_z'",file,count + 1,count);
          break;
        }
        path_bottom.push_back(zb);
        path_top.push_back(zt);
        count++;
      }
      fclose(fp);
      if (message[0] == '\0' && count == 0)
        snprintf(message,sizeof(message),"Fix platens: platen path file %s has no rows",file);
    }
  }
  MPI_Bcast(message,sizeof(message),MPI_CHAR,0,world);
  if (message[0] != '\0') error->all(FLERR,message);
  MPI_Bcast(&count,1,MPI_INT,0,world);
  path_bottom.resize(count);
  path_top.resize(count);
  MPI_Bcast(&path_bottom[0],count,MPI_DOUBLE,0,world);
  MPI_Bcast(&path_top[0],count,MPI_DOUBLE,0,world);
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

// Positions are already at this step's time when forces are computed: row ntimestep of the path.
int FixPlatens::path_row()
{
  const bigint n = update->ntimestep;
  if (n < 0 || n >= (bigint) path_bottom.size())
    error->all(FLERR,"Fix platens: the run goes beyond the last step of its platen path file");
  return (int) n;
}

void FixPlatens::post_force(int)
{
  double **x = atom->x;
  double **f = atom->f;
  double *radius = atom->radius;
  int *mask = atom->mask;
  const int nlocal = atom->nlocal;

  const int row = path_row();
  const double zb = path_bottom[row];
  const double zt = path_top[row];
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
  const int row = path_row();
  if (n == 2) return path_bottom[row];
  return path_top[row];
}
