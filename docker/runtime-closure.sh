#!/bin/bash
# Collects what the runtime image needs to run the given binaries: the files of their
# shared-library closure (ldd) that the base image does not already have, with the
# copyright file of every Debian package they come from. Run in the build stage; the
# runtime stage copies OUT over its root, so no -dev package (and none of the packages
# that Debian's OpenCV and PCL packages depend on but the binaries never load) is installed.
#   runtime-closure.sh --base BASE_PACKAGES --out OUT BIN...
# BASE_PACKAGES: `dpkg-query -W -f='${binary:Package}=${Version}\n'` of the base image,
# taken before anything was installed. A library whose package is in it, at that version,
# is left out (the runtime stage has it). Every library is copied dereferenced, under the
# name the loader looks for (its NEEDED name), in its directory with /lib resolved to
# /usr/lib (merged /usr). OUT/usr/share/doc/olivia/runtime-libraries.txt lists the
# packages, versions and files. Fails on a library ldd cannot find, one no package owns,
# or a package without a copyright file.
set -euo pipefail
base='' out=''
while [[ $# -gt 0 ]]; do
  case "$1" in
    --base) base=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --) shift; break ;;
    -*) echo "usage: runtime-closure.sh --base BASE_PACKAGES --out OUT BIN..." >&2; exit 2 ;;
    *) break ;;
  esac
done
if [[ -z "$base" || -z "$out" || $# -eq 0 ]]; then
  echo "usage: runtime-closure.sh --base BASE_PACKAGES --out OUT BIN..." >&2
  exit 2
fi
[[ -r "$base" ]] || { echo "runtime-closure: cannot read $base" >&2; exit 1; }

ldd_out=$(for bin in "$@"; do ldd "$bin"; done)
if grep -q 'not found' <<<"$ldd_out"; then
  echo "runtime-closure: ldd cannot resolve:" >&2
  grep 'not found' <<<"$ldd_out" >&2
  exit 1
fi
# "libfoo.so.1 => /path (0x...)" lines, and the loader's own "/lib64/ld-linux... (0x...)".
mapfile -t libs < <(awk '$2 == "=>" && $3 ~ /^\// {print $3} $1 ~ /^\// && $2 ~ /^\(0x/ {print $1}' <<<"$ldd_out" | sort -u)

# The package that owns each library: one pass over dpkg's file lists, trying the path,
# its target, and their merged-/usr twins (bookworm's packages install under /lib or /usr/lib).
candidates() {
  local p=$1 r
  r=$(readlink -f "$p")
  printf '%s\n' "$p" "$r" "/usr$p" "${p#/usr}" "/usr$r" "${r#/usr}"
}
declare -A owner_of=()
while IFS= read -r line; do
  pkg=$(basename "${line%%.list:*}")
  path=${line#*.list:}
  [[ -n "${owner_of[$path]:-}" ]] || owner_of[$path]=$pkg
done < <(for lib in "${libs[@]}"; do candidates "$lib"; done | sort -u \
           | grep -HxF -f - /var/lib/dpkg/info/*.list || true)
declare -A version_of=()
while IFS='=' read -r pkg ver; do version_of[$pkg]=$ver; done \
  < <(dpkg-query -W -f='${binary:Package}=${Version}\n')
owner() {
  local c
  while read -r c; do
    if [[ -n "${owner_of[$c]:-}" ]]; then echo "${owner_of[$c]}"; return 0; fi
  done < <(candidates "$1")
  return 1
}

mkdir -p "$out/usr/share/doc/olivia"
list="$out/usr/share/doc/olivia/runtime-libraries.txt"
printf '# Shared libraries copied into this image for oliviad and olivia (package version: files).\n' >"$list"
declare -A files_of=()
copied=0 skipped=0 bytes=0
for lib in "${libs[@]}"; do
  pkg=$(owner "$lib") || { echo "runtime-closure: no Debian package owns $lib" >&2; exit 1; }
  ver=${version_of[$pkg]:-}
  if grep -qxF "$pkg=$ver" "$base"; then
    skipped=$((skipped + 1))
    continue
  fi
  dir=$(readlink -f "$(dirname "$lib")")
  dest="$out$dir/$(basename "$lib")"
  mkdir -p "$out$dir"
  cp -L --preserve=mode "$lib" "$dest"
  bytes=$((bytes + $(stat -c %s "$dest")))
  copied=$((copied + 1))
  files_of[$pkg]+=" $dir/$(basename "$lib")"
done

for pkg in $(printf '%s\n' "${!files_of[@]}" | sort); do
  name=${pkg%%:*}
  src=/usr/share/doc/$name/copyright
  if [[ ! -e "$src" ]]; then
    echo "runtime-closure: $pkg has no $src (its licence must ship with its files)" >&2
    exit 1
  fi
  mkdir -p "$out/usr/share/doc/$name"
  cp -L "$src" "$out/usr/share/doc/$name/copyright"
  printf '%s %s:%s\n' "$name" "${version_of[$pkg]}" "${files_of[$pkg]}" >>"$list"
done
echo "runtime-closure: $copied libraries ($((bytes / 1048576)) MiB) from ${#files_of[@]} packages copied," \
     "$skipped already in the base image"
