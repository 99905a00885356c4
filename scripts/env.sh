# Environment the stack needs; sourced by scripts/*.sh and .ci/run.
# MJX on CPU is ~1000x slower with XLA's fusion emitters (docs/environment.md, pitfall 1).
case " ${XLA_FLAGS:-} " in
  *xla_cpu_use_fusion_emitters*) ;;
  *) export XLA_FLAGS="${XLA_FLAGS:-} --xla_cpu_use_fusion_emitters=false" ;;
esac
# XLA:CPU maps every call's buffers afresh (hundreds of MB for a multi-task training step); in 4 KB
# pages each call faults every page in. glibc >= 2.35 backs them with transparent huge pages when
# asked (where THP is "madvise" or "always"; elsewhere, and on an older glibc, it has no effect):
# docs/benchmarks.md, "Huge pages for XLA's buffers".
case ":${GLIBC_TUNABLES:-}:" in
  *glibc.malloc.hugetlb=*) ;;
  *) export GLIBC_TUNABLES="${GLIBC_TUNABLES:+$GLIBC_TUNABLES:}glibc.malloc.hugetlb=1" ;;
esac
# Menagerie resolves the Panda offline from here when the shared copy exists.
if [ -z "${MENAGERIE_ROOT:-}" ] && [ -d "$(pwd)/../shared/menagerie" ]; then
  export MENAGERIE_ROOT="$(cd ../shared/menagerie && pwd)"
fi
export MUJOCO_GL="${MUJOCO_GL:-egl}"
export PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-egl}"
