set -x
cd /work/big
bash train_job.sh evaluator s.zarr --model evaluator --time-limit 420 &
bash train_job.sh cat_evaluator s_cat.zarr --model evaluator --time-limit 420 &
wait
xargs -P 2 -L 1 bash train_job.sh < jobs.txt
echo ALLDONE
