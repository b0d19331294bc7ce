/* ----------------------------------------------------------------------
   demcross styles (LIGGGHTS-PUBLIC 3.8 and the LAMMPS plugin: the same file
   in styles/liggghts/ and styles/lammps/, no engine API in it)

   ServoWalls: the servo-controlled walls of loading.case = "triaxial", as
   demcross/loadcases/triaxial.py writes them (docs/load-cases.md, "The servo
   walls"), for fix platens ... servo. Six walls, in fix platens' order:
   bottom, top (normal to z), x low, x high, y low, y high. After the forces
   of step n (every wall at its step-n position) advance() takes each wall's
   push F and stiffness K (both summed over all ranks) and moves the walls
   to their step-(n+1) positions:
     target = servo_target(stress, n, ramp) times the wall's area at step n
              (a side wall normal to x: platen gap x the y walls' gap; normal
              to y: platen gap x the x walls' gap; a platen: the product of
              the side gaps);
     move   = servo_move(F, K, target, gain, max_move), toward the specimen;
   the platens are servo walls until step `consolidation`; from there on
   bottom = z_b(t_c) + s, top = z_t(t_c) - s, s the travel since t_c given
   per step (the platen path file in servo mode). servo_target and
   servo_move are demcross.laws.shared's, operation for operation, so that
   the walls follow the reference's to round-off.

   SPDX-License-Identifier: GPL-2.0-or-later
   This program is free software; you can redistribute it and/or modify it
   under the terms of the GNU General Public License as published by the
   Free Software Foundation; either version 2 of the License, or (at your
   option) any later version. It is distributed WITHOUT ANY WARRANTY; see
   the GNU General Public License for details.
------------------------------------------------------------------------- */

#ifndef DEMCROSS_SERVO_WALLS_H
#define DEMCROSS_SERVO_WALLS_H

namespace LAMMPS_NS {

// demcross.laws.shared.servo_target: the stress aimed at in step `step`, ramped from 0 over `ramp` steps
inline double servo_target(double stress, long long step, long long ramp)
{
  if (ramp <= 0 || step >= ramp) return stress;
  return stress * (double) step / (double) ramp;
}

// demcross.laws.shared.servo_move: `gain` of the move that would null the error on a rigid specimen,
// within +-max_move; max_move toward the specimen when nothing is near and the target is above the push
inline double servo_move(double force, double stiffness, double target, double gain, double max_move)
{
  double move;
  if (stiffness > 0.0) move = gain * (target - force) / stiffness;
  else if (target > force) move = max_move;
  else move = 0.0;
  if (move < -max_move) move = -max_move;
  if (move > max_move) move = max_move;
  return move;
}

class ServoWalls {
 public:
  enum { BOTTOM, TOP, X_LOW, X_HIGH, Y_LOW, Y_HIGH, WALLS };

  // positions: the six walls at step 0, in the order above
  ServoWalls(double stress, long long consolidation, long long ramp, double gain, double max_move,
             const double *positions)
    : stress(stress), consolidation(consolidation), ramp(ramp), gain(gain), max_move(max_move), step(0)
  {
    for (int w = 0; w < WALLS; w++) now[w] = at_forces[w] = positions[w];
    consolidated[0] = positions[BOTTOM];
    consolidated[1] = positions[TOP];
  }

  // +1: the wall pushes toward +axis (bottom, x low, y low); -1 the others
  static double inward(int wall) { return (wall % 2 == 0) ? 1.0 : -1.0; }
  static int axis(int wall) { return wall < X_LOW ? 2 : (wall < Y_LOW ? 0 : 1); }

  // the step whose forces are computed next, at the positions now()
  long long next_step() const { return step; }
  const double *positions() const { return now; }
  // where the walls were for the last step's forces (step next_step() - 1)
  const double *last_positions() const { return at_forces; }
  double reach() const { return max_move; }
  long long consolidation_steps() const { return consolidation; }

  // After step n = next_step()'s forces: push[w], stiffness[w] summed over all spheres; travel: the
  // platens' travel since the consolidation at step n + 1 (used from step consolidation + 1 on).
  void advance(const double *push, const double *stiffness, double travel)
  {
    const long long n = step;
    for (int w = 0; w < WALLS; w++) at_forces[w] = now[w];
    const double target = servo_target(stress, n, ramp);
    const double height = now[TOP] - now[BOTTOM];
    const double gap_x = now[X_HIGH] - now[X_LOW];
    const double gap_y = now[Y_HIGH] - now[Y_LOW];
    double area[WALLS];
    area[X_LOW] = area[X_HIGH] = height * gap_y;
    area[Y_LOW] = area[Y_HIGH] = height * gap_x;
    area[BOTTOM] = area[TOP] = gap_x * gap_y;
    double move[WALLS];
    for (int w = 0; w < WALLS; w++)
      move[w] = servo_move(push[w], stiffness[w], target * area[w], gain, max_move);
    for (int w = X_LOW; w < WALLS; w++) now[w] += inward(w) * move[w];
    if (n + 1 <= consolidation) {
      now[BOTTOM] = now[BOTTOM] + move[BOTTOM];
      now[TOP] = now[TOP] - move[TOP];
      if (n + 1 == consolidation) {
        consolidated[0] = now[BOTTOM];
        consolidated[1] = now[TOP];
      }
    } else {
      now[BOTTOM] = consolidated[0] + travel;
      now[TOP] = consolidated[1] - travel;
    }
    step = n + 1;
  }

 private:
  double stress;
  long long consolidation, ramp;
  double gain, max_move;
  long long step;
  double now[WALLS];
  double at_forces[WALLS];
  double consolidated[2];
};

}

#endif
