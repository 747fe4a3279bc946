set -x
cd /work/big
A=/work/main/.venv/bin/acbins
export OMP_NUM_THREADS=1
R=runs
/usr/bin/time -v $A evaluate s.zarr \
  --gonet $R/gonet_const_s0/last.pt --gonet $R/gonet_const_s1/last.pt --gonet $R/gonet_const_s2/last.pt \
  --gonet $R/gonet_fb_s0/last.pt --gonet $R/gonet_fb_s1/last.pt --gonet $R/gonet_fb_s2/last.pt \
  --graspnet $R/graspnet_s0/last.pt --graspnet $R/graspnet_s1/last.pt --graspnet $R/graspnet_s2/last.pt \
  --evaluator $R/evaluator/last.pt --objects test --views 3 --samples 400 --seed 0 --workers 2 \
  --judge both --pool-ignore epochs --out eval_obj > logs/eval_obj.log 2> logs/eval_obj.err
echo EVAL_OBJ_DONE
