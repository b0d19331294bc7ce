/* ----------------------------------------------------------------------
   demcross plugin for LAMMPS (22 Jul 2025, the `lammps` wheel on PyPI)

   Fix platens: two platens normal to z, below and above the specimen, that
   only push: a sphere of radius r whose centre is at distance h inside the
   platen's side is pushed with k_w * pi * r^2 * (r - h), also when h < 0
   (its centre has passed the platen). The platens' heights at every step
   come from a file, the platen path the other engines are given
   (demcross.law.platen_faces): for steps 0, 1, 2, ... two native doubles,
   bottom then top; forces at step n use row n (read when needed).

     fix ID group platens path FILE stiffness KW [sides XLO XHI YLO YHI]
         [servo STRESS CONSOLIDATION RAMP GAIN MAXMOVE BOTTOM0 TOP0] [friction MU KWS]

   With `sides`, four fixed side walls (confined compression,
   demcross/loadcases/confined.py) push as the platens do, with the same law:
   planes x = XLO, x = XHI, y = YLO, y = YHI pushing toward the specimen.

   With `servo` (case triaxial, after `sides`; the LIGGGHTS fix's keyword,
   the same servo_walls.h), the six walls are servo walls
   (demcross/loadcases/triaxial.py): the side walls start at XLO ... YHI,
   the platens at BOTTOM0, TOP0; after every step's forces each wall's push
   and stiffness (k_w pi r^2 of the spheres with penetration > -MAXMOVE)
   are summed over all ranks and the walls move for the next step. The path
   FILE then holds, per step, the platens' travel since step CONSOLIDATION
   (bottom, top; each toward the centre), which moves them from there on. A
   run's set-up at a step whose forces are already done (the deck's next
   segment) computes them again where the walls were, without moving them.

   With `friction` (the parallel-bond law; the LIGGGHTS fix of the same name
   has the same keyword), every wall also carries a tangential force on each
   sphere it touches, incremental like pair style linear/friction's:
   KWS * pi * r^2 per unit of the tangential displacement of the sphere's
   material at the contact point (the middle of the penetration), slipping
   at MU times the wall's push; its torque turns the sphere. That force is
   history, per sphere and wall, kept with the atom; no increment in a run's
   set-up (update->setupflag). Without `friction` nothing of this runs (the
   paper's law, bit for bit).

   Global vector: 1 force on the bottom platen, 2 force on the top platen
   (both along z, compression positive), 3 bottom height, 4 top height,
   5-8 the forces on the side walls x low, x high, y low, y high
   (compression positive; 0 without `sides`), 9-12 the side walls'
   positions x low, x high, y low, y high (where the last forces saw them).

   SPDX-License-Identifier: GPL-2.0-or-later
   This program is free software; you can redistribute it and/or modify it
   under the terms of the GNU General Public License as published by the
   Free Software Foundation; either version 2 of the License, or (at your
   option) any later version. It is distributed WITHOUT ANY WARRANTY; see
   the GNU General Public License for details.
------------------------------------------------------------------------- */

#ifndef DEMCROSS_LMP_FIX_PLATENS_H
#define DEMCROSS_LMP_FIX_PLATENS_H

#include "fix.h"

namespace LAMMPS_NS {

class FixPlatens : public Fix {
 public:
  FixPlatens(class LAMMPS *, int, char **);
  ~FixPlatens() override;
  int setmask() override;
  void setup(int) override;
  void post_force(int) override;
  double compute_vector(int) override;

  double memory_usage() override;
  void grow_arrays(int) override;
  void copy_arrays(int, int, int) override;
  int pack_exchange(int, double *) override;
  int unpack_exchange(int, double *) override;

 private:
  double wall_stiffness;
  class StepPath *path;    // the platen path: bottom, top height per step

  bool sides;
  double side_at[4];    // x low, x high, y low, y high

  class ServoWalls *servo;    // nullptr without `servo`
  double local_servo[12];     // each wall's push, then its stiffness (servo_walls.h's order)
  double total_servo[12];

  bool friction;
  double mu, shear_stiffness;
  double **shear;    // per atom: the tangential force of each wall (bottom, top, x low, x high, y low,
                     // y high) on it, 3 values each

  double local_forces[6];    // bottom, top, then the four side walls
  double total_forces[6];
  bool forces_summed;

  const double *heights();
  void walls_at(double *at);
  void rub(int i, int wall, int axis, double toward, double penetration, double push);
};

}    // namespace LAMMPS_NS

#endif
