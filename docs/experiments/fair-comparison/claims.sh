# Issue 25, step 4: claims with the issue-25 statistics (run from the repository root).
set -ex
D=docs/experiments/fair-comparison
R=docs/evaluation/issue13/runs
C="--compare gonet[y8p4]/pca graspnet topk_success"
# the committed issue-13 reports, as they are (no model run): each run once, paired by seed
# (from the runs' config.json), every interval; the category split read as one
nice -n 10 python scripts/claims_from_report.py docs/evaluation/issue13/obj/report.json \
  --runs-dir $R --out $D/issue13_obj_claims.md \
  --compare "gonet[y8p4#4]/pca" graspnet topk_success --compare "gonet[y8p4#4]/pca" graspnet topk_success_physics > /dev/null
nice -n 10 python scripts/claims_from_report.py docs/evaluation/issue13/cat/report.json \
  --runs-dir $R --held-out categories --out $D/issue13_cat_claims.md $C \
  --compare "gonet[y8p4]/pca" graspnet topk_success_physics > /dev/null
# the re-evaluation (eval_obj.sh): its report.json holds the training seeds and budgets
if [ -f $D/obj/report.json ]; then
  nice -n 10 python scripts/claims_from_report.py $D/obj/report.json --out $D/obj/claims.md $C > /dev/null
fi
