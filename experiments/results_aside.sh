#!/usr/bin/env bash
# Move experiments/results out of the checkout for the length of a device call, and back.
# A device call sends the working tree (tracked files included) and takes at most 64 MiB; the committed results
# (metrics, curves, plots) are past that, and no run on the GPU reads them.
# Usage (from anywhere in the checkout):
#   bash experiments/results_aside.sh hide      # refuses while anything under experiments/results is uncommitted
#   bash experiments/results_aside.sh restore   # puts it back (or, where the aside copy is gone, checks it out)
# ASIDE: where the results wait (default: beside the checkout, ../.results_aside). A session cut off between the two
# finds the results deleted in `git status`: run `restore` (or `git checkout -- experiments/results`).
set -euo pipefail
root=$(git rev-parse --show-toplevel)
res=$root/experiments/results
aside=${ASIDE:-$root/../.results_aside}
case "${1:-}" in
  hide)
    [ -d "$res" ] || { echo "nothing to hide: $res is not there" >&2; exit 1; }
    if [ -n "$(git -C "$root" status --porcelain -- experiments/results)" ]; then
      echo "experiments/results has uncommitted changes; commit them first:" >&2
      git -C "$root" status --short -- experiments/results | head >&2
      exit 1
    fi
    [ -e "$aside" ] && { echo "$aside already exists; restore or remove it first" >&2; exit 1; }
    mv "$res" "$aside"
    echo "results moved to $aside"
    ;;
  restore)
    if [ -d "$aside" ]; then
      [ -e "$res" ] && { echo "$res exists as well as $aside; compare them by hand" >&2; exit 1; }
      mv "$aside" "$res"
    else
      git -C "$root" checkout -- experiments/results
    fi
    echo "results restored"
    ;;
  *)
    echo "usage: bash experiments/results_aside.sh hide|restore" >&2
    exit 2
    ;;
esac
