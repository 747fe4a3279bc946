cd /work/big
until grep -q ALLDONE train_all.log; do sleep 5; done
xargs -P 2 -L 1 bash train_job.sh < jobs2.txt
echo RETRAIN_DONE
bash eval_obj.sh > eval_obj.out 2>&1
