#!/usr/bin/env bash
# The online fine-tuning study of docs/online.md, one job per call, each for one 1-thread lane:
#   results/online/run.sh model S [VARIANT] [CONFIG]  train the model of training seed S on CONFIG
#                                                (configs/CONFIG.yaml, default maze; VARIANT: a configs/variants/
#                                                or configs/methods/ overlay, e.g. entropy_policy or leap)
#   results/online/run.sh model_close S          the same model on GoToObjMazeS4Close, whose demonstrations
#                                                open doors (the reference for the skill G2Close needs)
#   results/online/run.sh pilot NAME S FLAGS...  fine-tune it on GoToObjMazeS4G2Close, 4 rounds, scored on
#                                                validation maps (20 maps x 2 starts): to choose the settings
#   results/online/run.sh curve NAME S ROW FLAGS...  the learning curve: 8 rounds of 100 episodes on ROW,
#                                                the paper's test protocol at rounds 0, 4 and 8 (the maze rows'
#                                                online episodes capped at 128 steps); NAME
#                                                policy_model*: the entropy_policy model, leap*: LEAP's; the
#                                                row's own config: maze, multiroom or keycorridor; a G2Close
#                                                pilot of that NAME and seed is continued, its first 4 rounds)
#   results/online/run.sh reference MODEL S PRESET ROW   the offline model (MODEL: default, policy_model or
#                                                close) of seed S on ROW's test maps under a planner preset
#   results/online/run.sh collect                copy every run's light files (settings, state, evaluations)
#                                                to results/online/runs/ and write curve.{json,md,png}
#                                                and mechanism.md (toggles, rooms left, per round)
# The runs named *_cut ran with --cut-loops, the default since; every other curve and pilot (policy_model,
# policy_model_b14, policy_model_t15, leap, ...) ran before it and is its command with --no-cut-loops added
# (a folder refuses another setting in one line).
# Work folders under $WORK (default runs/online). A stopped job resumes when called again the same way.
set -euo pipefail
cd "$(dirname "$0")/../.."
WORK=${WORK:-runs/online}
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}

model_dir() { echo "$WORK/models/${3:-maze}${2:+_$2}_s$1"; }  # seed, variant, config
row_config() { case "$1" in GoToObjMaze*) echo maze ;; MultiRoom*) echo multiroom ;; KeyCorridor*) echo keycorridor ;;
  *) echo "no model config for row $1" >&2; exit 2 ;; esac; }
name_variant() { case "$1" in policy_model*) echo entropy_policy ;; leap*) echo leap ;; *) echo "" ;; esac; }
best() {  # the checkpoint selected by val/success, as the benchmark selects it
  ls -t "$1"/checkpoints/best-*.ckpt "$1"/*/version_*/checkpoints/best-*.ckpt 2>/dev/null | head -1
}

case "${1:-}" in
  model)
    S=$2; V=${3:-}; C=${4:-maze}; D=$(model_dir "$S" "$V" "$C")
    overlay=configs/methods/adaptformer.yaml
    if [ -n "$V" ]; then overlay=configs/variants/$V.yaml; [ -f "$overlay" ] || overlay=configs/methods/$V.yaml; fi
    resume=(); [ -n "$(ls "$D"/*/version_*/checkpoints/last.ckpt 2>/dev/null)" ] && resume=(--ckpt_path last)
    adaptformer fit --config configs/$C.yaml --config "$overlay" --seed_everything "$S" "${resume[@]}" \
      --trainer.default_root_dir "$D" --trainer.logger.init_args.save_dir "$D" --trainer.enable_progress_bar false ;;
  model_close)
    S=$2; D=$(model_dir "$S" close)
    resume=(); [ -n "$(ls "$D"/*/version_*/checkpoints/last.ckpt 2>/dev/null)" ] && resume=(--ckpt_path last)
    adaptformer fit --config configs/maze.yaml --data.env GoToObjMazeS4Close --seed_everything "$S" "${resume[@]}" \
      --trainer.default_root_dir "$D" --trainer.logger.init_args.save_dir "$D" --trainer.enable_progress_bar false ;;
  pilot)
    NAME=$2; S=$3; shift 3; V=$(name_variant "$NAME")
    adaptformer finetune --ckpt "$(best "$(model_dir "$S" "$V")")" --env GoToObjMazeS4G2Close \
      --out "$WORK/pilot/$NAME" --train-seed "$S" --rounds 4 --episodes 100 --max-steps 128 \
      --eval-every 4 --eval-split val --eval-episodes 20 --eval-starts 2 --no-progress "$@" ;;
  curve)
    NAME=$2; S=$3; ROW=$4; shift 4; V=$(name_variant "$NAME"); C=$(row_config "$ROW")
    out="$WORK/curve/${ROW}__${NAME}__s$S"
    # the maze rows: 128 of the level's 288 steps (a failed episode is the expensive one); MultiRoomN2S4 and
    # KeyCorridorS3R3: the level's own limit (their successes take up to 40 and 270 steps)
    cap=(); [ "$C" = maze ] && cap=(--max-steps 128)
    # a pilot of the same settings is the curve's first 4 rounds: the curve continues it
    if [ "$ROW" = GoToObjMazeS4G2Close ] && [ -d "$WORK/pilot/$NAME" ] && [ ! -e "$out" ] && [ "$S" = \
        "$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['train_seed'])" "$WORK/pilot/$NAME/finetune.json")" ]; then
      mkdir -p "$WORK/curve"; ln -s "$(cd "$WORK/pilot/$NAME" && pwd)" "$out"
    fi
    adaptformer finetune --ckpt "$(best "$(model_dir "$S" "$V" "$C")")" --env "$ROW" --out "$out" \
      --train-seed "$S" --rounds 8 --episodes 100 "${cap[@]}" --eval-every 4 --no-progress "$@" ;;
  reference)
    M=$2; S=$3; P=$4; ROW=$5; V=""
    C=$(row_config "$ROW")
    case "$M" in policy_model|leap) V=$(name_variant "$M") ;; close) V=close ;; default) V="" ;; *) echo "unknown model $M"; exit 2 ;; esac
    adaptformer test --ckpt "$(best "$(model_dir "$S" "$V" "$C")")" --env "$ROW" --preset "$P" --no-progress \
      --out "$WORK/reference/${M}__${P}__${ROW}__s$S" ;;
  collect)
    for run in "$WORK"/pilot/* "$WORK"/curve/*; do
      [ -f "$run/finetune.json" ] || continue
      dest=results/online/runs/$(basename "$(dirname "$run")")/$(basename "$run")
      mkdir -p "$dest"
      cp "$run/finetune.json" "$dest/"; [ -f "$run/state.json" ] && cp "$run/state.json" "$dest/"
      for ev in "$run"/eval*/round-*; do
        [ -f "$ev/results.json" ] || continue
        # a pilot's own evaluations are its validation maps; a curve continuing it holds the test ones
        [[ "$run" == */pilot/* && "$ev" != */eval-val/* ]] && continue
        mkdir -p "$dest/$(basename "$(dirname "$ev")")/$(basename "$ev")"
        cp "$ev"/results.json "$ev"/results.md "$dest/$(basename "$(dirname "$ev")")/$(basename "$ev")/"
      done
    done
    refs=()
    for ref in "$WORK"/reference/*; do
      [ -f "$ref/results.json" ] || continue
      dest=results/online/runs/reference/$(basename "$ref"); mkdir -p "$dest"
      cp "$ref"/results.json "$ref"/results.md "$dest/"
      name=$(basename "$ref"); label=${name%__s*}; refs+=(--reference "offline ${label//__/ }=$dest/results.json")
    done
    runs=(); for run in "$WORK"/pilot/* "$WORK"/curve/*; do [ -L "$run" ] || { [ -f "$run/state.json" ] && runs+=("$run"); }; done
    [ ${#runs[@]} -gt 0 ] && python results/online/mechanism.py "${runs[@]}" > results/online/mechanism.md
    ls -d results/online/runs/pilot/* >/dev/null 2>&1 && \
      adaptformer finetune report results/online/runs/pilot/* --split val --out results/online/pilot
    ls -d results/online/runs/curve/* >/dev/null 2>&1 && \
      adaptformer finetune report results/online/runs/curve/* --split test "${refs[@]}" --out results/online ;;
  *) sed -n 2,20p "$0"; exit 2 ;;
esac
