#!/usr/bin/env bash
# The benchmarks on a GPU, by section, from the repo root:  bash bench/gpu.sh SECTION...
#   latency       whole-drawing latency of every model, batch 1 and 1024, loop and unrolled, dense row (bench.latency)
#   latency_cb    the same (no dense row) with XLA's CUDA-graph command buffers extended to loops
#   multi         multi-task drawing latency per model (bench.latency_multi)
#   kernel        the Pallas reservoir kernel vs the gather vs a dense product: values, gradients (bench.pallas_gpu)
#   kernel_sweep  its block shapes on the 21-step fused chain, beside the gather (bench.pallas_gpu --sweep)
#   matvec        21 dependent reservoir products, Bernoulli and fixed fan-in, pallas vs gather (bench.matvec)
#   train_step    one LASA BPTT step, teacher forcing and own predictions, pallas vs gather (bench.train_step)
#   sim           writer env-steps/s against batch, bare mjx.step vs the full control step (bench.sim)
#   control_step  one writer control step, forward and forward + backward, against batch and variants
#                 (bench.control_step; CONTROL_VARIANTS=ik1,dt5ms: only those, in that order, beside the default)
#   grad          one end-to-end gradient step, 64 arms x 1000 points, jax.checkpoint on and off (bench.sim_grad)
#   grad_cb       the same with command buffers over loops and the writer's inner loops unrolled
#   throughput    end-to-end gradient steps over batch, points and writer knobs (bench.sim_throughput)
#   export_check  an eval.export artifact from another machine (.gpx/) and one made here redraw their rollouts
# Each section runs under its own time cap (CAP_<SECTION>, seconds), writes its log to $OUT/<section>.log as it
# goes (its data files beside it) and prints its tables. Setup (carried wheels, the writer XML): bench/gpu_setup.sh.
set -u
cd "$(dirname "$0")/.."
[ $# -gt 0 ] || { awk 'NR > 1 && !/^#/ { exit } NR > 1 { sub(/^# ?/, ""); print }' "$0"; exit 2; }
SECTIONS=" $* "
KNOWN=" latency latency_cb multi kernel kernel_sweep matvec train_step sim control_step grad grad_cb throughput export_check "
for s in $SECTIONS; do case "$KNOWN" in *" $s "*) ;; *) echo "unknown section $s; known:$KNOWN"; exit 2 ;; esac; done
source bench/gpu_setup.sh || { echo "wheel install failed"; exit 1; }
OUT="${OUT:-runs/gpu}"; mkdir -p "$OUT"
CB_FLAGS="${CB_FLAGS:---xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL}"
XML="${ESL_MJX_WRITER_XML:+--model-xml $ESL_MJX_WRITER_XML}"
{ nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
  python3 -c "import jax, mujoco, flax, optax; print('jax', jax.__version__, 'mujoco', mujoco.__version__, 'flax', flax.__version__, 'optax', optax.__version__, jax.devices())"
} 2>&1 | tee "$OUT/device.txt"

# The gradient grid: every row compiled at once into a persistent cache (compile s: an upper bound, under
# contention), then timed one by one from it (compile s: a cache load); rows past BUDGET s are skipped.
throughput() {
  local dir=/tmp/throughput cache="${CACHE:-/tmp/jaxcache_sim}" t0=$SECONDS budget=${BUDGET:-400}
  local fast="--unroll on --ik-iterations 1 --timesteps 0.005"  # every knob towards fewer kernels
  mkdir -p "$dir" "$cache"
  export XLA_PYTHON_CLIENT_MEM_FRACTION=${XLA_PYTHON_CLIENT_MEM_FRACTION:-0.92}  # batch 4096 may need > 75 %
  local rows=(  # name|extra XLA_FLAGS|arguments, in order of importance (the budget cuts the tail)
    "base_b64_p1000||--batches 64 --points 1000 --steps 1"
    "fast_cb_b64_p1000|$CB_FLAGS|--batches 64 --points 1000 --steps 1 $fast"
    "cb_unroll_b64_p1000|$CB_FLAGS|--batches 64 --points 1000 --steps 1 --unroll on"
    "ik1_b64_p1000||--batches 64 --points 1000 --steps 1 --ik-iterations 1"
    "sub2_b64_p1000||--batches 64 --points 1000 --steps 1 --timesteps 0.005"
    "b1024_p241||--batches 1024 --points 241"
    "b4096_p241||--batches 4096 --points 241"
    "fast_cb_b4096_p241|$CB_FLAGS|--batches 4096 --points 241 $fast"
    "b4096_p49||--batches 4096 --points 49"
  )
  one() {  # phase, name, extra XLA_FLAGS, time cap (s), arguments...
    local phase=$1 name=$2 flags=$3 cap=$4; shift 4
    # --foreground: in the section's process group, so the section's own cap stops it too
    env XLA_FLAGS="${XLA_FLAGS:-} $flags" timeout --foreground "$cap" python3 -m bench.sim_throughput "$@" $XML \
      --compilation-cache "$cache" --json "$dir/${phase}_$name.json" > "$dir/${phase}_$name.log" 2>&1 \
      || echo "FAILED rc=$?" >> "$dir/${phase}_$name.log"
  }
  local row name flags args left t
  echo "=== phase 1: ${#rows[@]} compiles in parallel (cap 240 s each), t=$((SECONDS - t0)) s"
  for row in "${rows[@]}"; do
    IFS='|' read -r name flags args <<< "$row"
    XLA_PYTHON_CLIENT_PREALLOCATE=false one compile "$name" "$flags" 240 $args --compile-only &
  done
  wait
  grep -l FAILED "$dir"/compile_*.log 2>/dev/null | sed 's/^/compile failed: /'
  echo "=== phase 2: timing one row at a time, t=$((SECONDS - t0)) s"
  for row in "${rows[@]}"; do
    IFS='|' read -r name flags args <<< "$row"
    left=$((budget - (SECONDS - t0)))
    if [ "$left" -lt 40 ]; then echo "SKIPPED $name (${left} s left)" | tee "$dir/run_$name.log"; continue; fi
    t=$SECONDS
    one run "$name" "$flags" $(( left < 120 ? left : 120 )) $args
    echo "$name: $((SECONDS - t)) s$(grep -q FAILED "$dir/run_$name.log" && echo ', FAILED (see the log)')"
    grep -h '^| [0-9]' "$dir/run_$name.log" | tail -n 1
    tar -czf "$OUT/throughput.tgz" -C "$dir" .  # every row's JSON and log so far, one file
  done
  echo "=== compile (phase 1, parallel: upper bounds)"
  python3 -m bench.sim_throughput --table "$dir"/compile_*.json 2>&1
  echo "=== timed (phase 2; compile s = cache load)"
  python3 -m bench.sim_throughput --table "$dir"/run_*.json 2>&1
  tar -czf "$OUT/throughput.tgz" -C "$dir" .
}

# Before the call, on the other machine (another JAX version; platforms cpu and cuda), into .gpx/ (carried):
#   ESL_MATVEC=gather python -m train.lasa --model esl --variant esl_cv --shape Sshape --protocol heldout --fold 0 --workdir .gpx/export_run
#   ESL_MATVEC=gather python -m eval.export --run .gpx/export_run --out .gpx/policy_cpu.jaxexport --batch 1
# --batch 1: a held-out fold draws one demo, and an artifact of another batch rounds differently.
export_check() {
  export ESL_MATVEC=gather
  ls .gpx
  echo "== (1) artifact exported elsewhere, redrawn here"
  python3 examples/redraw_exported.py --artifact .gpx/policy_cpu.jaxexport --rollouts .gpx/export_run/rollouts.npz
  echo "== (2) trained, exported and redrawn here"
  python3 -m train.lasa --model esl --variant esl_cv --shape Sshape --protocol heldout --fold 0 --workdir /tmp/exp_gpu --no-progress
  python3 -m eval.export --run /tmp/exp_gpu --out /tmp/exp_gpu.jaxexport --batch 1
  python3 examples/redraw_exported.py --artifact /tmp/exp_gpu.jaxexport --rollouts /tmp/exp_gpu/rollouts.npz
  cp /tmp/exp_gpu/metrics.json "$OUT/export_check_metrics.json"
}
export -f throughput export_check
export OUT CB_FLAGS XML

section() {  # name, default time cap (s), command...
  local name=$1 cap_var="CAP_${1^^}" cap; shift
  cap=${!cap_var:-$1}; shift
  case " $SECTIONS " in *" $name "*) ;; *) return 0 ;; esac
  echo "=== $name (cap ${cap}s): $*"
  local t0=$SECONDS rc=0
  timeout "$cap" "$@" > "$OUT/$name.log" 2>&1 || rc=$?
  grep '^|' "$OUT/$name.log" | tail -n 60
  [ $rc -ne 0 ] && { echo "FAILED: $name rc=$rc (124: its ${cap}s cap); last lines of $OUT/$name.log:"; tail -n 25 "$OUT/$name.log"; }
  echo "=== $name: rc=$rc in $((SECONDS - t0)) s"
}

latency=(python3 -m bench.latency --batch 1 1024 --repeats ${LATENCY_REPEATS:-50} --unroll 1 all)
grad=(python3 -m bench.sim_grad --batch 64 --points 1000 --steps ${GRAD_STEPS:-3} --remat ${GRAD_REMAT:-both} $XML)
with_cb=(env XLA_FLAGS="${XLA_FLAGS:-} $CB_FLAGS")
section latency 100 "${latency[@]}" ${LATENCY_DENSE---dense}
section latency_cb 100 "${with_cb[@]}" "${latency[@]}"
section multi 50 python3 -m bench.latency_multi
section kernel 45 python3 -m bench.pallas_gpu --batch 1 64 1024 --json "$OUT/kernel.json"
section kernel_sweep 50 python3 -m bench.pallas_gpu --batch 1 1024 --sweep --no-check --repeats 20 --json "$OUT/kernel_sweep.json"
section matvec 45 python3 -m bench.matvec --batch 1 64 1024 --repeats 20
section train_step 75 python3 -m bench.train_step --kernels pallas gather --steps 5
section sim 120 python3 -m bench.sim --batches ${SIM_BATCHES:-1,1024,4096,16384} --steps 10 $XML
section control_step 300 python3 -m bench.control_step --batch 1024 64 --variants "${CONTROL_VARIANTS:-all}" \
  --variant-batch 1024 --out "$OUT" $XML
section grad 200 "${grad[@]}"
section grad_cb 200 "${with_cb[@]}" "${grad[@]}" --unroll
section throughput 420 bash -c throughput
section export_check 300 bash -c export_check
exit 0
