set -ex
A=/work/main/.venv/bin/acbins
cd /work/big
/usr/bin/time -v $A synth src --objects 150 --seed 0 --grasps 1000 2> synth.time
/usr/bin/time -v $A render src --out s.zarr --views 20 --split-test 0.2 --workers 2 --points 1024 2> render.time
/usr/bin/time -v $A label s.zarr --ny 8 --np 4 --workers 2 2> label.time
$A split s.zarr --out s_cat.zarr --by category --test 0.2 --seed 0 --json > split_cat.json
$A stats s.zarr > stats.txt
$A stats s_cat.zarr > stats_cat.txt
