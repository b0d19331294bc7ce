/* ----------------------------------------------------------------------
   demcross styles for LIGGGHTS-PUBLIC 3.8 (LAMMPS-derived)

   contact_kinematics.h for WIDTH pairs side by side (structure of arrays):
   the same operations in the same order, lane by lane, so that each lane
   has the bits the scalar helpers give (IEEE arithmetic is per lane). The
   scalar helpers' branches are selects here: each lane takes the value its
   branch gives. Used by bond style parallel and pair style linear/friction
   inside functions cloned for AVX2 and plain x86-64 (target_clones, chosen
   at run time): the AVX2 clone does not enable FMA, so no product and sum
   are contracted into one rounding.

   SPDX-License-Identifier: GPL-2.0-or-later
   This program is free software; you can redistribute it and/or modify it
   under the terms of the GNU General Public License as published by the
   Free Software Foundation; either version 2 of the License, or (at your
   option) any later version. It is distributed WITHOUT ANY WARRANTY; see
   the GNU General Public License for details.
------------------------------------------------------------------------- */
#ifndef LMP_DEMCROSS_CONTACT_LANES_H
#define LMP_DEMCROSS_CONTACT_LANES_H

#include <cmath>
#include "contact_kinematics.h"

namespace LAMMPS_NS {
namespace lanes {

const int WIDTH = 4;
typedef double Lanes __attribute__((vector_size(WIDTH * sizeof(double))));
typedef long long Mask __attribute__((vector_size(WIDTH * sizeof(double))));
// Inlined into each clone of the kernels, so that their vectors never cross a call (whose ABI differs
// between the clones: what GCC's -Wpsabi warns of, silenced here for that reason).
#define LANES_INLINE inline __attribute__((always_inline))
#pragma GCC diagnostic ignored "-Wpsabi"

LANES_INLINE Lanes splat(double a) { return Lanes{a, a, a, a}; }

LANES_INLINE Lanes gather(const double *const *lane, int k)
{
  return Lanes{lane[0][k], lane[1][k], lane[2][k], lane[3][k]};
}

LANES_INLINE Lanes dot(const Lanes *a, const Lanes *b) { return a[0]*b[0] + a[1]*b[1] + a[2]*b[2]; }

LANES_INLINE void cross(const Lanes *a, const Lanes *b, Lanes *c)
{
  c[0] = a[1]*b[2] - a[2]*b[1];
  c[1] = a[2]*b[0] - a[0]*b[2];
  c[2] = a[0]*b[1] - a[1]*b[0];
}

// IEEE square roots, lane by lane (SSE2's, on every x86-64)
LANES_INLINE Lanes root(const Lanes &a)
{
#if defined(__x86_64__)
  typedef double Pair __attribute__((vector_size(2 * sizeof(double))));
  const Pair lo = __builtin_ia32_sqrtpd(Pair{a[0], a[1]});
  const Pair hi = __builtin_ia32_sqrtpd(Pair{a[2], a[3]});
  return Lanes{lo[0], lo[1], hi[0], hi[1]};
#else
  return Lanes{sqrt(a[0]), sqrt(a[1]), sqrt(a[2]), sqrt(a[3])};
#endif
}

// PlaneFollower, lane by lane: the rotation onto the new plane, then the twirl
struct PlaneFollowers {
  Lanes k[3], c, k_scale, cs, sn, omc;
  const Lanes *n;
  Mask rotates, scales, twirls;

  LANES_INLINE void set(const Lanes *old_normal, const Lanes *normal, const Lanes &angle)
  {
    n = normal;
    cross(old_normal,normal,k);
    c = dot(old_normal,normal);
    const Lanes zero = splat(0.0), one = splat(1.0);
    rotates = (k[0] != zero) | (k[1] != zero) | (k[2] != zero);
    scales = ~rotates & (c != one);
    k_scale = one / (one + c);
    twirls = angle != zero;
    // cos_sin of contact_kinematics.h: its two series for every lane, and itself (libm's cos and sin) for
    // the lanes that need it, which a step hardly ever has
    const Lanes size = angle < zero ? -angle : angle;
    const Lanes a2 = angle * angle;
    const Lanes c_short = one - splat(0.5) * a2;
    const Lanes s_short = angle - angle * a2 * splat(1.0 / 6.0);
    const Lanes c_long = one - a2 * (splat(0.5) - a2 * (splat(1.0 / 24.0) - a2 * splat(1.0 / 720.0)));
    const Lanes s_long = angle * (one - a2 * (splat(1.0 / 6.0) - a2 * (splat(1.0 / 120.0) - a2 * splat(1.0 / 5040.0))));
    const Mask short_angle = size < splat(1e-5);
    cs = short_angle ? c_short : c_long;
    sn = short_angle ? s_short : s_long;
    const Mask wide = twirls & ~(size < splat(1e-2));
    for (int l = 0; l < WIDTH; l++)
      if (wide[l]) {
        double c_lane, s_lane;
        cos_sin(angle[l],c_lane,s_lane);
        cs[l] = c_lane;
        sn[l] = s_lane;
      }
    omc = one - cs;
  }

  LANES_INLINE void apply(Lanes *v) const
  {
    Lanes kv[3], turned[3];
    cross(k,v,kv);
    const Lanes along = dot(k,v) * k_scale;
    for (int q = 0; q < 3; q++) {
      turned[q] = c * v[q] + kv[q] + along * k[q];
      v[q] = rotates ? turned[q] : (scales ? c * v[q] : v[q]);
    }
    Lanes nv_cross[3];
    cross(n,v,nv_cross);
    const Lanes nv = dot(n,v) * omc;
    for (int q = 0; q < 3; q++) {
      turned[q] = cs * v[q] + sn * nv_cross[q] + nv * n[q];
      v[q] = twirls ? turned[q] : v[q];
    }
  }
};

// PairGeometry, lane by lane: the unit normal from i to j, the gap and the arms
struct PairGeometries {
  Lanes n[3], r, gap, arm_i, arm_j;

  LANES_INLINE void set(const Lanes *d, const Lanes &r2, const Lanes &ri, const Lanes &rj)
  {
    r = root(r2);
    const Lanes inv_r = splat(1.0) / r;
    for (int q = 0; q < 3; q++) n[q] = d[q] * inv_r;
    gap = r - ri - rj;
    arm_i = ri + splat(0.5) * gap;
    arm_j = rj + splat(0.5) * gap;
  }

  LANES_INLINE void slip_velocity(const Lanes *vi, const Lanes *vj, const Lanes *wi, const Lanes *wj, Lanes *u) const
  {
    Lanes s[3], sn[3];
    for (int q = 0; q < 3; q++) s[q] = arm_i * wi[q] + arm_j * wj[q];
    cross(s,n,sn);
    for (int q = 0; q < 3; q++) u[q] = (vj[q] - vi[q]) - sn[q];
  }

  LANES_INLINE Lanes twirl_angle(const Lanes *wi, const Lanes *wj, double dt) const
  {
    Lanes spin[3];
    for (int q = 0; q < 3; q++) spin[q] = wi[q] + wj[q];
    return splat(0.5) * dot(spin,n) * splat(dt);
  }

  LANES_INLINE void moments(const Lanes *Fs, const Lanes *M, Lanes *mi, Lanes *mj) const
  {
    Lanes t[3];
    cross(n,Fs,t);
    for (int q = 0; q < 3; q++) {
      mj[q] = M[q] - arm_j * t[q];
      mi[q] = -M[q] - arm_i * t[q];
    }
  }
};

}
}

#endif
