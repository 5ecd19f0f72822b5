# Sourced by scripts/build_*.sh: render synthetic head sets in the background, each reused when it exists.
# The sourcing script sets WI (the wheelintent command), WORK (where the sets go) and optionally
# RENDER_ARGS (synth arguments every set of that build shares).
RENDER_PIDS=()
render() {  # NAME SYNTH-ARGS...: start rendering $WORK/NAME in the background unless it exists
  local name=$1; shift
  # shellcheck disable=SC2086  # RENDER_ARGS is a list of words
  [ -f "$WORK/$name/dataset.json" ] || $WI synth --indicator head ${RENDER_ARGS:-} --out "$WORK/$name" "$@" &
  RENDER_PIDS+=("$!")
}
waitall() {  # wait for every render started; fail if any failed (by PID: one that already ended counts too)
  local rc=0 p
  for p in "${RENDER_PIDS[@]}"; do wait "$p" || rc=$?; done
  RENDER_PIDS=()
  return "$rc"
}
