set -x
cd /work/big
A=/work/main/.venv/bin/acbins
until grep -q ALLDONE train_all.log; do sleep 10; done
until grep -q RETRAIN_DONE retrain.log; do sleep 10; done
until grep -q EVAL_OBJ_DONE eval_obj.out; do sleep 10; done
export OMP_NUM_THREADS=1
R=runs
/usr/bin/time -v $A evaluate s_cat.zarr \
  --gonet $R/cat_gonet_fb_s0/last.pt --gonet $R/cat_gonet_fb_s1/last.pt --gonet $R/cat_gonet_fb_s2/last.pt \
  --graspnet $R/cat_graspnet_s0/last.pt --graspnet $R/cat_graspnet_s1/last.pt --graspnet $R/cat_graspnet_s2/last.pt \
  --evaluator $R/cat_evaluator/last.pt --objects test --views 3 --samples 400 --seed 0 --workers 2 \
  --judge both --out eval_cat > logs/eval_cat.log 2> logs/eval_cat.err
echo EVAL_CAT_DONE
