#!/bin/sh
# A stand-in for ccx in tests/simloop.rs (cargo test runs without CalculiX): `fake_solver.sh MODE -i JOB` reads the
# mesh's nodes from mesh.inp and writes JOB.dat as ccx does, one displacement block of set ALL per increment
# (times 0.25, 0.5, 0.75, 1), the displacement at time t being t times a fixed field:
#   gentle  u = (0.1 y, -0.1 y)             (a mild shear and compression: every quad stays good)
#   harsh   u = (4 y, 0)                    (a shear of 4: a square's angle goes to 14 degrees, SJ 0.24)
#   stop    as gentle, but only up to time 0.5, then "*ERROR: too many cutbacks" and exit 1
#   fold    u = (0, -0.3 x y)               (the strip's top edge swings down through its bottom edge at t = 0.5)
mode=$1
job=$3
[ "$2" = "-i" ] || { echo "usage: fake_solver.sh MODE -i JOB" >&2; exit 2; }
awk -v mode="$mode" '
  /^\*NODE *$/ { innode = 1; next }
  /^\*/ { innode = 0 }
  innode { split($0, f, ","); n++; id[n] = f[1] + 0; x[n] = f[2] + 0; y[n] = f[3] + 0 }
  END {
    last = (mode == "stop") ? 2 : 4
    for (k = 1; k <= last; k++) {
      t = k / 4
      printf "\n displacements (vx,vy,vz) for set ALL and time  %.7E\n\n", t
      for (i = 1; i <= n; i++) {
        if (mode == "harsh") { ux = 4 * y[i]; uy = 0 }
        else if (mode == "fold") { ux = 0; uy = -0.3 * x[i] * y[i] }
        else { ux = 0.1 * y[i]; uy = -0.1 * y[i] }
        printf "%10d  %.6E  %.6E  0.000000E+00\n", id[i], t * ux, t * uy
      }
    }
  }' mesh.inp > "$job.dat"
if [ "$mode" = stop ]; then
  echo " *ERROR: too many cutbacks"
  exit 1
fi
echo " Job finished"
