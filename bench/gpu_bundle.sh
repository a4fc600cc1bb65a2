#!/usr/bin/env bash
# The GPU session's packages in the fewest device calls. A call sends the tree
# (~34 MiB) and its carry within 64 MiB, so Warp, OIDN, Mitsuba and the two wheels
# (~164 MiB, staged as gpu_session.sh's header says) go as one tar cut in parts of
# PART (20M: the tree, ~40 MiB on 2026-12-25, plus a part under 64 MiB; make it
# smaller as the tree grows).
#   here:   bash bench/gpu_bundle.sh pack            -> .gpu/b.0 ... .gpu/b.8
#           (NO_MITSUBA=1: without the Mitsuba peer, seven parts)
#   there:  call k < last, carry [.gpu/b.k]:  bash bench/gpu_bundle.sh put k
#           last call, carry [.gpu/b.5, .commit]: bash bench/gpu_bundle.sh put 5 && \
#               bash bench/gpu_bundle.sh unpack && STEPS="..." bash bench/gpu_session.sh
set -eu
case "${1:-}" in
  pack)
    tmp=$(mktemp -d)
    cp .gpu/w.0* .gpu/oidn.0* "$tmp"/ && cp .whl/*.whl "$tmp"/
    [ -n "${NO_MITSUBA:-}" ] || cp .gpu/mitsuba.tar.xz "$tmp"/
    tar -cf "$tmp.tar" -C "$tmp" . && rm -f .gpu/b.* && split -b "${PART:-20M}" -d -a 1 "$tmp.tar" .gpu/b.
    rm -rf "$tmp" "$tmp.tar"; ls -l .gpu/b.* ;;
  put)
    mkdir -p /tmp/gpu/parts && cp ".gpu/b.$2" /tmp/gpu/parts/ && ls /tmp/gpu/parts ;;
  unpack)
    mkdir -p /tmp/gpu/bundle /tmp/gpu/site /tmp/gpu/whl
    cat /tmp/gpu/parts/b.* | tar -x -C /tmp/gpu/bundle
    cat /tmp/gpu/bundle/w.0* | tar -xJ -C /tmp/gpu/site
    cat /tmp/gpu/bundle/oidn.0* | tar -xJ -C /tmp/gpu/site
    [ ! -f /tmp/gpu/bundle/mitsuba.tar.xz ] || mv /tmp/gpu/bundle/mitsuba.tar.xz /tmp/gpu/
    mv /tmp/gpu/bundle/*.whl /tmp/gpu/whl/
    rm -rf /tmp/gpu/bundle /tmp/gpu/parts; ls /tmp/gpu/site | head -20 ;;
  *) echo "usage: gpu_bundle.sh pack | put K | unpack" >&2; exit 2 ;;
esac
