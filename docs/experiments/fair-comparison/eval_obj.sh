# Issue 25, step 4: the committed issue-13 checkpoints re-evaluated with the issue-25 evaluator
# (identity-keyed samples, equal-budget records, GraspNet given 4800 draws per view so that its
# filtered rows reach GoNet's number of kept samples). Oracle world, 3 training seeds as they
# exist. Run from the store's folder (data.sh of docs/evaluation/issue13 rebuilds s.zarr);
# R points at the committed runs.
set -ex
A=${A:-acbins}
R=${R:-docs/evaluation/issue13/runs}
OUT=${OUT:-obj}
export OMP_NUM_THREADS=1
nice -n 10 $A evaluate s.zarr \
  --gonet $R/gonet_fb_s0/last.pt --gonet $R/gonet_fb_s1/last.pt --gonet $R/gonet_fb_s2/last.pt \
  --graspnet $R/graspnet_s0/last.pt --graspnet $R/graspnet_s1/last.pt --graspnet $R/graspnet_s2/last.pt \
  --evaluator $R/evaluator/last.pt --objects ${OBJECTS:-test} --views ${VIEWS:-3} --samples 400 \
  --graspnet-draws 4800 --strategies ${STRATEGIES:-pca} --no-baselines --judge oracle --seed 0 \
  --workers ${WORKERS:-2} --pool-ignore epochs --out $OUT
