# usage: train_job.sh NAME STORE ARGS...   (one CPU thread; log and /usr/bin/time per run)
set -e
name=$1; store=$2; shift 2
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
cd /work/big
if [ -f runs/$name/DONE ]; then exit 0; fi
/usr/bin/time -v /work/main/.venv/bin/acbins train $store --preset cpu-small --epochs 1000 --device cpu --out runs/$name "$@" > logs/$name.log 2> logs/$name.err
touch runs/$name/DONE
