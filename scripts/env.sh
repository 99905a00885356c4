# Environment the stack needs; sourced by scripts/*.sh and .ci/run.
# MJX on CPU is ~1000x slower with XLA's fusion emitters (docs/environment.md, pitfall 1).
case " ${XLA_FLAGS:-} " in
  *xla_cpu_use_fusion_emitters*) ;;
  *) export XLA_FLAGS="${XLA_FLAGS:-} --xla_cpu_use_fusion_emitters=false" ;;
esac
# Menagerie resolves the Panda offline from here when the shared copy exists.
if [ -z "${MENAGERIE_ROOT:-}" ] && [ -d "$(pwd)/../shared/menagerie" ]; then
  export MENAGERIE_ROOT="$(cd ../shared/menagerie && pwd)"
fi
export MUJOCO_GL="${MUJOCO_GL:-egl}"
export PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-egl}"
