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
NOTE="> **Note (issue 25):** this run (3 views) was made before \`acbins.evaluate.budget.draw_order\`: GoNet's PCA samples counted as draws in blocks (all of +v2's bin, then -v2's), so GoNet's coverage and success-coverage **at k kept samples and at fewer than 400 draws are biased down** here. Its paper metrics, its yields (draws per in-bin grasp) and its coverage at 400 draws use every draw and stand; the kept-budget numbers are those of \`../obj_v1/\` (1 view, fixed)."
if [ -f $D/obj/report.json ]; then
  nice -n 10 python scripts/claims_from_report.py $D/obj/report.json --out $D/obj/claims.md $C > /dev/null
  { echo "$NOTE"; echo; cat $D/obj/claims.md; } > $D/obj/claims.tmp && mv $D/obj/claims.tmp $D/obj/claims.md
  grep -q "Note (issue 25)" $D/obj/report.md || { { echo "$NOTE"; echo; cat $D/obj/report.md; } > $D/obj/report.tmp && mv $D/obj/report.tmp $D/obj/report.md; }
fi
if [ -f $D/obj_v1/report.json ]; then
  nice -n 10 python scripts/claims_from_report.py $D/obj_v1/report.json --out $D/obj_v1/claims.md $C > /dev/null
fi
