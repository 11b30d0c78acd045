#!/usr/bin/env bash
# Regenerates the README gallery (docs/gallery/*.png) from the command line tools.
# Run from the repository root: bash docs/gallery/make.sh   (about 20 minutes on 2 cores)
set -euo pipefail
out=docs/gallery
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
vbijax verify --out "$work/verify"
cp "$work/verify/fig_8_4.png" "$work/verify/fig_8_5.png" "$out/"
vbijax simulate examples/half_car.toml -o "$work/half_car.npz" -q
for kind in histories spectra contact road; do
  vbijax plot "$work/half_car.npz" -o "$out/half_car_$kind.png" --kind "$kind" --dpi 80
done
vbijax sweep examples/sweep_quarter_car.toml -o "$work/qc/"
vbijax plot "$work/qc/" -o "$out/sweep_quarter_car.png" --dpi 80
python benchmarks/identify.py --only damaged --coverage-cases 0 --out "$work/identify"
# The case not reached, with its posterior drawn by NUTS beside the Laplace band (~10 min).
python benchmarks/identify.py --only road_unknown --coverage-cases 0 --posterior 300 --out "$work/identify"
cp "$work/identify/identify_damaged.png" "$work/identify/identify_road_unknown.png" "$out/"
# A campaign case: logger-sampled data of a finer model at a 1 mg floor (~3 min).
python benchmarks/identify.py --only campaign_given_1khz --coverage-cases 0 --out "$work/identify"
cp "$work/identify/campaign_given_1khz.png" "$out/"
