/* ----------------------------------------------------------------------
   demcross plugin for LAMMPS (22 Jul 2025, the `lammps` wheel on PyPI)

   SPDX-License-Identifier: GPL-2.0-or-later
   This program is free software; you can redistribute it and/or modify it
   under the terms of the GNU General Public License as published by the
   Free Software Foundation; either version 2 of the License, or (at your
   option) any later version. It is distributed WITHOUT ANY WARRANTY; see
   the GNU General Public License for details.
------------------------------------------------------------------------- */

#include "fix_platens.h"

#include <cmath>
#include <cstring>
#include "contact_kinematics.h"  // slip and cross3, as the contacts'
#include "atom.h"
#include "error.h"
#include "memory.h"
#include "../liggghts/servo_walls.h"  // the LIGGGHTS styles' servo, one file for both
#include "step_path.h"
#include "update.h"
#include "utils.h"

using namespace LAMMPS_NS;
using namespace FixConst;

FixPlatens::FixPlatens(LAMMPS *lmp, int narg, char **arg) : Fix(lmp, narg, arg)
{
  path = nullptr;
  shear = nullptr;
  servo = nullptr;
  const char *usage = "fix ID group platens path FILE stiffness KW [sides XLO XHI YLO YHI] "
                      "[servo STRESS CONSOLIDATION RAMP GAIN MAXMOVE BOTTOM0 TOP0] [friction MU KWS]";
  if (narg < 7 || strcmp(arg[3], "path") != 0 || strcmp(arg[5], "stiffness") != 0)
    error->all(FLERR, "Illegal fix platens command: {}", usage);
  sides = friction = false;
  mu = shear_stiffness = 0.0;
  for (int k = 0; k < 4; k++) side_at[k] = 0.0;
  int iarg = 7;
  if (iarg < narg && strcmp(arg[iarg], "sides") == 0) {
    if (iarg + 5 > narg) error->all(FLERR, "Illegal fix platens command: {}", usage);
    sides = true;
    for (int k = 0; k < 4; k++) side_at[k] = utils::numeric(FLERR, arg[iarg + 1 + k], false, lmp);
    if (!(side_at[0] < side_at[1] && side_at[2] < side_at[3]))
      error->all(FLERR, "Illegal fix platens command: side walls need XLO < XHI and YLO < YHI");
    iarg += 5;
  }
  double servo_args[7];
  bool servoed = false;
  if (iarg < narg && strcmp(arg[iarg], "servo") == 0) {
    if (iarg + 8 > narg) error->all(FLERR, "Illegal fix platens command: {}", usage);
    for (int k = 0; k < 7; k++) servo_args[k] = utils::numeric(FLERR, arg[iarg + 1 + k], false, lmp);
    if (!sides || !(servo_args[3] > 0.0 && servo_args[3] <= 1.0) || !(servo_args[4] > 0.0) ||
        servo_args[2] < 0.0 || servo_args[1] < 1.0)
      error->all(FLERR, "Fix platens servo needs sides, 0 < GAIN <= 1, MAXMOVE > 0, RAMP >= 0, CONSOLIDATION >= 1");
    servoed = true;
    iarg += 8;
  }
  if (iarg < narg && strcmp(arg[iarg], "friction") == 0) {
    if (iarg + 3 > narg) error->all(FLERR, "Illegal fix platens command: {}", usage);
    friction = true;
    mu = utils::numeric(FLERR, arg[iarg + 1], false, lmp);
    shear_stiffness = utils::numeric(FLERR, arg[iarg + 2], false, lmp);
    if (mu < 0.0 || shear_stiffness < 0.0) error->all(FLERR, "Illegal fix platens command: MU, KWS >= 0");
    if (!(atom->radius_flag && atom->omega_flag && atom->torque_flag)) error->all(FLERR, "Fix platens friction requires atom style sphere");
    iarg += 3;
  }
  if (iarg != narg) error->all(FLERR, "Illegal fix platens command: {}", usage);
  wall_stiffness = utils::numeric(FLERR, arg[6], false, lmp);
  if (wall_stiffness < 0.0) error->all(FLERR, "Illegal fix platens command: KW < 0");
  if (!atom->radius_flag) error->all(FLERR, "Fix platens requires atom attribute radius");
  if (servoed) {
    path = new StepPath(error, arg[4], "Fix platens", "platen travel", "(bottom, top)");
    const double start[6] = {servo_args[5], servo_args[6], side_at[0], side_at[1], side_at[2], side_at[3]};
    servo = new ServoWalls(servo_args[0], (long long) servo_args[1], (long long) servo_args[2], servo_args[3],
                           servo_args[4], start);
  } else
    path = new StepPath(error, arg[4], "Fix platens", "platen path", "(bottom, top)");
  for (int k = 0; k < 12; k++) local_servo[k] = total_servo[k] = 0.0;

  vector_flag = 1;
  size_vector = 12;
  global_freq = 1;
  extvector = 0;

  for (int k = 0; k < 6; k++) local_forces[k] = total_forces[k] = 0.0;
  forces_summed = false;

  if (friction) {
    maxexchange = 18;
    FixPlatens::grow_arrays(atom->nmax);
    atom->add_callback(Atom::GROW);
    for (int i = 0; i < atom->nlocal; i++)
      for (int k = 0; k < 18; k++) shear[i][k] = 0.0;
  }
}

FixPlatens::~FixPlatens()
{
  if (friction) atom->delete_callback(id, Atom::GROW);
  memory->destroy(shear);
  delete path;
  delete servo;
}

// Heights at this step: positions are already at this step's time when forces are computed.
const double *FixPlatens::heights()
{
  return path->at(update->ntimestep);
}

// The six walls (bottom, top, x low, x high, y low, y high) for this step's forces: the path's heights and
// the fixed sides, or the servo's positions (those of the last forces in a set-up at a step already done).
void FixPlatens::walls_at(double *at)
{
  if (servo) {
    const bigint n = update->ntimestep;
    const double *from = nullptr;
    if (n == servo->next_step())
      from = servo->positions();
    else if (n + 1 == servo->next_step())
      from = servo->last_positions();
    else
      error->all(FLERR, "Fix platens servo: step {} is neither the next step nor the last one done", n);
    for (int k = 0; k < 6; k++) at[k] = from[k];
    return;
  }
  const double *z = heights();
  at[0] = z[0];
  at[1] = z[1];
  for (int k = 0; k < 4; k++) at[2 + k] = side_at[k];
}

int FixPlatens::setmask()
{
  return POST_FORCE;
}

void FixPlatens::setup(int vflag)
{
  post_force(vflag);
}

void FixPlatens::post_force(int)
{
  double **x = atom->x;
  double **f = atom->f;
  const double *radius = atom->radius;
  const int *mask = atom->mask;
  const int nlocal = atom->nlocal;

  double at[6];
  walls_at(at);
  const double zb = at[0];
  const double zt = at[1];
  const double *side_now = at + 2;
  double bottom = 0.0, top = 0.0;
  double side[4] = {0.0, 0.0, 0.0, 0.0};
  // the servo's step: not in a set-up at a step already done
  const bool servo_step = servo && update->ntimestep == servo->next_step();
  const double reach = servo ? -servo->reach() : 0.0;    // penetration above which a sphere counts in K
  double stiffness[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};

  for (int i = 0; i < nlocal; i++) {
    if (!(mask[i] & groupbit)) continue;
    const double r = radius[i];
    const double kA = wall_stiffness * M_PI * r * r;
    const double pen_bottom = r - (x[i][2] - zb);
    const double pen_top = r - (zt - x[i][2]);
    if (servo_step) {    // demcross.laws.shared.servo_contacts: the spheres a move can reach
      if (pen_bottom > reach) stiffness[0] += kA;
      if (pen_top > reach) stiffness[1] += kA;
      for (int axis = 0; axis < 2; axis++) {
        if (r - (x[i][axis] - side_now[2 * axis]) > reach) stiffness[2 + 2 * axis] += kA;
        if (r - (side_now[2 * axis + 1] - x[i][axis]) > reach) stiffness[3 + 2 * axis] += kA;
      }
    }
    if (pen_bottom > 0.0) {
      const double fz = kA * pen_bottom;
      f[i][2] += fz;
      bottom += fz;
      if (friction) rub(i, 0, 2, 1.0, pen_bottom, fz);
    } else if (friction)
      rub(i, 0, 2, 1.0, 0.0, 0.0);
    if (pen_top > 0.0) {
      const double fz = kA * pen_top;
      f[i][2] -= fz;
      top += fz;
      if (friction) rub(i, 1, 2, -1.0, pen_top, fz);
    } else if (friction)
      rub(i, 1, 2, -1.0, 0.0, 0.0);
    // The side walls, as demcross.loadcases.confined.wall_forces: penetration = r minus the centre's
    // distance inside the wall, pushing only.
    if (!sides) continue;
    for (int axis = 0; axis < 2; axis++) {
      const double pen_low = r - (x[i][axis] - side_now[2 * axis]);
      if (pen_low > 0.0) {
        const double push = kA * pen_low;
        f[i][axis] += push;
        side[2 * axis] += push;
        if (friction) rub(i, 2 + 2 * axis, axis, 1.0, pen_low, push);
      } else if (friction)
        rub(i, 2 + 2 * axis, axis, 1.0, 0.0, 0.0);
      const double pen_high = r - (side_now[2 * axis + 1] - x[i][axis]);
      if (pen_high > 0.0) {
        const double push = kA * pen_high;
        f[i][axis] -= push;
        side[2 * axis + 1] += push;
        if (friction) rub(i, 3 + 2 * axis, axis, -1.0, pen_high, push);
      } else if (friction)
        rub(i, 3 + 2 * axis, axis, -1.0, 0.0, 0.0);
    }
  }
  local_forces[0] = bottom;
  local_forces[1] = top;
  for (int k = 0; k < 4; k++) local_forces[2 + k] = side[k];
  forces_summed = false;
  if (!servo_step) return;
  // the servo walls move on for the next step (servo_walls.h): pushes and stiffnesses of every rank
  for (int k = 0; k < 6; k++) {
    local_servo[k] = local_forces[k];
    local_servo[6 + k] = stiffness[k];
  }
  MPI_Allreduce(local_servo, total_servo, 12, MPI_DOUBLE, MPI_SUM, world);
  for (int k = 0; k < 6; k++) total_forces[k] = total_servo[k];
  forces_summed = true;
  const bigint next = update->ntimestep + 1;
  const double travel = next > (bigint) servo->consolidation_steps() ? path->at(next)[0] : 0.0;
  servo->advance(total_servo, total_servo + 6, travel);
}

// The tangential force of wall `wall` (normal along `axis`, pointing `toward` the specimen: +1 or -1) on
// sphere i: incremental, from the tangential velocity of the sphere's material at the contact point (the
// walls move along their normals only), slipping at mu * push; zero once the sphere has left it.
void FixPlatens::rub(int i, int wall, int axis, double toward, double penetration, double push)
{
  double *s = shear[i] + 3 * wall;
  if (penetration <= 0.0) {
    s[0] = s[1] = s[2] = 0.0;
    return;
  }
  const double r = atom->radius[i];
  // from the centre to the contact point: against the wall's normal, to the middle of the penetration
  double arm[3] = {0.0, 0.0, 0.0};
  arm[axis] = -toward * (r - 0.5 * penetration);
  if (!update->setupflag) {    // LAMMPS recomputes a run's first forces in its set-up: no increment then
    double spin[3];
    cross3(atom->omega[i], arm, spin);
    const double dt = update->dt;
    double du[3];
    for (int k = 0; k < 3; k++) du[k] = (atom->v[i][k] + spin[k]) * dt;
    du[axis] = 0.0;    // du - (du.n_w) n_w: the walls move along their normals only
    const double kA = shear_stiffness * (M_PI * (r * r));
    for (int k = 0; k < 3; k++) s[k] -= kA * du[k];
  }
  slip(s, mu * push);
  double t[3];
  cross3(arm, s, t);
  for (int k = 0; k < 3; k++) {
    atom->f[i][k] += s[k];
    atom->torque[i][k] += t[k];
  }
}

double FixPlatens::memory_usage()
{
  return friction ? (double) atom->nmax * 18 * sizeof(double) : 0.0;
}

void FixPlatens::grow_arrays(int nmax)
{
  memory->grow(shear, nmax, 18, "fix_platens:shear");
}

void FixPlatens::copy_arrays(int i, int j, int)
{
  for (int k = 0; k < 18; k++) shear[j][k] = shear[i][k];
}

int FixPlatens::pack_exchange(int i, double *buf)
{
  for (int k = 0; k < 18; k++) buf[k] = shear[i][k];
  return 18;
}

int FixPlatens::unpack_exchange(int nlocal, double *buf)
{
  for (int k = 0; k < 18; k++) shear[nlocal][k] = buf[k];
  return 18;
}

double FixPlatens::compute_vector(int n)
{
  if (n < 2 || (n >= 4 && n < 8)) {
    if (!forces_summed) {
      MPI_Allreduce(local_forces, total_forces, 6, MPI_DOUBLE, MPI_SUM, world);
      forces_summed = true;
    }
    return total_forces[n < 2 ? n : n - 2];
  }
  // where this step's forces saw the walls (the servo has moved them on since)
  double at[6];
  if (servo) {
    const double *last = servo->last_positions();
    for (int k = 0; k < 6; k++) at[k] = last[k];
  } else
    walls_at(at);
  return n < 4 ? at[n - 2] : at[n - 6];
}
