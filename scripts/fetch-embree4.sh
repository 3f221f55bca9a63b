#!/usr/bin/env bash
# fetch-embree4.sh - fetch Embree 4 (and a runtime new enough for it) from
# Debian 13 "trixie" into a private prefix, without touching the system's apt
# configuration, package lists or installed packages.
#
# Usage:
#   eval "$(scripts/fetch-embree4.sh [PREFIX])"
#
# PREFIX defaults to ${EMBREE4_PREFIX:-$HOME/.cache/ember/embree4}.
#
# The Debian binary packages are downloaded with `apt-get download` using a
# private sources list, lists folder, cache and status file (all in a
# temporary folder), from the same mirror that the system's own Debian
# sources use, and unpacked with `dpkg -x`. Nothing is installed.
#
# On success, stdout carries only `export NAME=value` lines:
#   EMBREE4_ROOT          the prefix
#   EMBREE4_VERSION       Embree version from rtcore_config.h (e.g. 4.3.3)
#   EMBREE_INCLUDE_DIR    <prefix>/usr/include (holds embree4/rtcore.h)
#   EMBREE_LIB_DIR        folder holding libembree4.so
#   EMBREE4_LD_SO         the trixie dynamic loader inside the prefix
#   EMBREE4_LIBRARY_PATH  colon-separated library folders inside the prefix
# Everything else (progress, diagnostics) goes to stderr.
#
# The trixie libembree4 needs a newer glibc/libstdc++ than bookworm's, so a
# program linked against it is run through the prefix's loader:
#   "$EMBREE4_LD_SO" --library-path "$EMBREE4_LIBRARY_PATH" ./program
# and linked with: -L"$EMBREE_LIB_DIR" -lembree4 -Wl,--allow-shlib-undefined
#
# Environment knobs (all optional):
#   EMBREE4_PREFIX   default prefix when no argument is given
#   EMBREE4_SUITE    Debian suite to fetch from (default: trixie)
#   EMBREE4_MIRROR   Debian mirror base URI (default: the one the system's
#                    sources use for its own release)
#   EMBREE4_KEYRING  keyring for signed-by= (default: the Debian archive
#                    keyring, if present)
#   EMBREE4_FORCE=1  download and unpack again even if the prefix is complete

set -euo pipefail

readonly PACKAGES=(
    libembree4-4
    libembree-dev
    libtbb12
    libtbbmalloc2
    libtbbbind-2-5
    libhwloc15
    libstdc++6
    libgcc-s1
    libc6
)

SUITE="${EMBREE4_SUITE:-trixie}"
PREFIX="${1:-${EMBREE4_PREFIX:-$HOME/.cache/ember/embree4}}"

log() { printf 'fetch-embree4: %s\n' "$*" >&2; }
die() {
    log "error: $*"
    exit 1
}

# ---------------------------------------------------------------------------
# Locating things inside a prefix
# ---------------------------------------------------------------------------

multiarch_triplet() {
    local t=""
    t="$(dpkg-architecture -qDEB_HOST_MULTIARCH 2>/dev/null)" ||
        t="$(gcc -print-multiarch 2>/dev/null)" || t=""
    if [[ -z "$t" ]]; then
        case "$(dpkg --print-architecture 2>/dev/null || uname -m)" in
            amd64 | x86_64) t=x86_64-linux-gnu ;;
            arm64 | aarch64) t=aarch64-linux-gnu ;;
            *) die "cannot determine the multiarch triplet" ;;
        esac
    fi
    printf '%s\n' "$t"
}

# Folder holding libembree4.so* (the real file or its links), or nothing.
find_embree_lib_dir() {
    local root=$1 f
    f="$(find "$root" \( -type f -o -type l \) -name 'libembree4.so*' \
        -not -path "$root/.*" -print -quit 2>/dev/null)" || true
    [[ -n "$f" ]] && dirname "$f"
    return 0
}

# The dynamic loader shipped by libc6 inside the prefix (a regular file).
find_ld_so() {
    local root=$1 triplet=$2 d f
    for d in "usr/lib/$triplet" "lib/$triplet" usr/lib64 lib64 usr/lib lib; do
        for f in "$root/$d"/ld-linux*.so.*; do
            if [[ -f "$f" && ! -L "$f" ]]; then
                printf '%s\n' "$f"
                return 0
            fi
        done
    done
    for d in "usr/lib/$triplet" "lib/$triplet" usr/lib64 lib64 usr/lib lib; do
        for f in "$root/$d"/ld-linux*.so.*; do
            if [[ -e "$f" ]]; then
                printf '%s\n' "$f"
                return 0
            fi
        done
    done
    return 0
}

prefix_complete() {
    local root=$1 triplet=$2
    [[ -f "$root/usr/include/embree4/rtcore.h" ]] || return 1
    [[ -n "$(find_embree_lib_dir "$root")" ]] || return 1
    [[ -n "$(find_ld_so "$root" "$triplet")" ]] || return 1
}

# ---------------------------------------------------------------------------
# Finding the mirror the system already uses
# ---------------------------------------------------------------------------

# Prints "URI SUITE" pairs for every enabled `deb` entry of the system's
# sources, from both one-line *.list files and deb822 *.sources files.
system_source_pairs() {
    local f
    local -a lists=() sources=()
    [[ -f /etc/apt/sources.list ]] && lists+=(/etc/apt/sources.list)
    for f in /etc/apt/sources.list.d/*.list; do
        [[ -f "$f" ]] && lists+=("$f")
    done
    for f in /etc/apt/sources.list.d/*.sources; do
        [[ -f "$f" ]] && sources+=("$f")
    done
    if ((${#lists[@]})); then
        awk '
            /^[[:space:]]*deb[[:space:]]/ {
                line = $0
                sub(/#.*/, "", line)
                gsub(/\[[^]]*\]/, " ", line)
                n = split(line, F, " ")
                if (n >= 3) print F[2], F[3]
            }' "${lists[@]}"
    fi
    if ((${#sources[@]})); then
        awk '
            function flush(   n, m, i, j, U, S) {
                if (types ~ /(^|[[:space:]])deb([[:space:]]|$)/ && enabled != "no") {
                    n = split(uris, U, " ")
                    m = split(suites, S, " ")
                    for (i = 1; i <= n; i++)
                        for (j = 1; j <= m; j++)
                            print U[i], S[j]
                }
                types = uris = suites = ""
                enabled = "yes"
            }
            BEGIN { enabled = "yes" }
            FNR == 1 { flush() }
            /^[[:space:]]*#/ { next }
            /^[[:space:]]*$/ { flush(); next }
            /^[[:space:]]/ { next }   # continuation line of a multi-line field
            {
                key = tolower($0); sub(/:.*/, "", key)
                val = $0; sub(/^[^:]*:[[:space:]]*/, "", val); sub(/[[:space:]]+$/, "", val)
                if (key == "types") types = val
                else if (key == "uris") uris = val
                else if (key == "suites") suites = val
                else if (key == "enabled") enabled = tolower(val)
            }
            END { flush() }' "${sources[@]}"
    fi
}

detect_mirror() {
    if [[ -n "${EMBREE4_MIRROR:-}" ]]; then
        printf '%s\n' "${EMBREE4_MIRROR%/}"
        return 0
    fi
    local codename="" pairs uri
    if [[ -r /etc/os-release ]]; then
        codename="$(. /etc/os-release && printf '%s' "${VERSION_CODENAME:-}")"
    fi
    codename="${codename:-bookworm}"

    # apt itself parses both source formats; ask it first, then fall back to
    # reading the files directly.
    # shellcheck disable=SC2016  # $(...) here are apt format fields
    pairs="$(apt-get indextargets --format '$(REPO_URI) $(RELEASE)' \
        'Created-By: Packages' 2>/dev/null || true)"
    pairs+=$'\n'"$(system_source_pairs)"

    uri="$(awk -v c="$codename" '
        $1 ~ /^https?:\/\// && $2 == c { print $1; exit }' <<<"$pairs")"
    if [[ -z "$uri" ]]; then
        # Any Debian archive entry that is not a security archive.
        uri="$(awk '
            $1 ~ /^https?:\/\// && $2 !~ /-security$/ && $1 !~ /security/ {
                print $1; exit
            }' <<<"$pairs")"
    fi
    [[ -n "$uri" ]] || die "no Debian mirror found in /etc/apt/sources.list{,.d}; set EMBREE4_MIRROR"
    log "system sources use $uri for $codename"
    printf '%s\n' "${uri%/}"
}

# ---------------------------------------------------------------------------
# Private apt
# ---------------------------------------------------------------------------

WORK=""
STAGE=""
cleanup() {
    [[ -n "$WORK" && -d "$WORK" ]] && rm -rf -- "$WORK"
    [[ -n "$STAGE" && -d "$STAGE" ]] && rm -rf -- "$STAGE"
    return 0
}

APT_OPTS=()

setup_private_apt() {
    local mirror=$1 keyring opts=""
    mkdir -p "$WORK/etc" "$WORK/state/lists/partial" "$WORK/cache/archives/partial" \
        "$WORK/log" "$WORK/debs"
    : >"$WORK/state/status"

    keyring="${EMBREE4_KEYRING:-/usr/share/keyrings/debian-archive-keyring.gpg}"
    if [[ -f "$keyring" ]]; then
        opts="[signed-by=$keyring] "
    else
        log "warning: keyring $keyring not found; relying on apt's trusted keys"
    fi
    printf 'deb %s%s %s main\n' "$opts" "$mirror" "$SUITE" >"$WORK/etc/sources.list"

    # APT_CONFIG is read before apt.conf.d, so this is the only way to keep the
    # system's apt.conf.d hooks (update/dpkg Post-Invoke scripts, appstream
    # index targets) out of the private runs. The system's Acquire settings
    # (proxies, Check-Valid-Until, ...) are carried over unchanged.
    {
        printf 'Dir::Etc::Parts "/dev/null";\n'
        printf 'Dir::Etc::Main "/dev/null";\n'
        apt-config dump Acquire 2>/dev/null | grep -v '^Acquire::IndexTargets' || true
    } >"$WORK/apt.conf"

    APT_OPTS=(
        -o "Dir::Etc::SourceList=$WORK/etc/sources.list"
        -o "Dir::Etc::SourceParts=/dev/null"
        -o "Dir::Etc::Preferences=/dev/null"
        -o "Dir::Etc::PreferencesParts=/dev/null"
        -o "Dir::State=$WORK/state"
        -o "Dir::State::Lists=$WORK/state/lists"
        -o "Dir::State::status=$WORK/state/status"
        -o "Dir::Cache=$WORK/cache"
        -o "Dir::Log=$WORK/log"
        -o "APT::Sandbox::User=$(id -un)"
        -o "APT::Get::List-Cleanup=false"
        -o "Acquire::Languages=none"
    )
}

papt() {
    local tool=$1
    shift
    APT_CONFIG="$WORK/apt.conf" "$tool" "${APT_OPTS[@]}" "$@"
}

candidate_version() {
    papt apt-cache policy "$1" 2>/dev/null |
        awk '$1 == "Candidate:" && $2 != "(none)" && !found { print $2; found = 1 }'
}

# Maps a wanted package name to the name that exists in the private lists
# (handles renames such as the 64-bit time_t "t64" ones).
resolve_package() {
    local name=$1 cand provider
    for cand in "$name" "${name}t64"; do
        if [[ -n "$(candidate_version "$cand")" ]]; then
            printf '%s\n' "$cand"
            return 0
        fi
    done
    provider="$(papt apt-cache showpkg "$name" 2>/dev/null |
        awk '/^Reverse Provides:/ { f = 1; next } f && NF && !found { print $1; found = 1 }')"
    if [[ -n "$provider" && -n "$(candidate_version "$provider")" ]]; then
        printf '%s\n' "$provider"
        return 0
    fi
    return 1
}

# ---------------------------------------------------------------------------
# Unpacking
# ---------------------------------------------------------------------------

# dpkg -x keeps symlinks as they are; absolute ones would point into the host
# system. Rewrite every absolute symlink whose target exists in the tree to a
# relative one.
relativize_symlinks() {
    local root=$1 link target dest rel
    while IFS= read -r -d '' link; do
        target="$(readlink -- "$link")"
        [[ "$target" == /* ]] || continue
        dest="$root$target"
        if [[ -e "$dest" || -L "$dest" ]]; then
            rel="$(realpath -s -m --relative-to="$(dirname -- "$link")" -- "$dest")"
            ln -sfn -- "$rel" "$link"
        else
            log "note: leaving absolute symlink ${link#"$root"/} -> $target (target not in prefix)"
        fi
    done < <(find "$root" -type l -print0)
}

ensure_dev_symlink() {
    local root=$1 dir so
    dir="$(find_embree_lib_dir "$root")"
    [[ -n "$dir" ]] || die "libembree4.so* not found after unpacking"
    if [[ -e "$dir/libembree4.so" ]]; then
        return 0
    fi
    if [[ -e "$dir/libembree4.so.4" ]]; then
        so=libembree4.so.4
    else
        so="$(find "$dir" -maxdepth 1 -type f -name 'libembree4.so.*' -printf '%f\n' |
            sort -V | tail -n 1)"
    fi
    [[ -n "$so" ]] || die "no libembree4.so.* file in $dir"
    ln -sfn -- "$so" "$dir/libembree4.so"
    log "created $dir/libembree4.so -> $so"
}

fetch_into_stage() {
    local mirror name resolved deb
    local -a wanted=()
    mirror="$(detect_mirror)"
    setup_private_apt "$mirror"

    log "updating private package lists for $SUITE from $mirror"
    papt apt-get -q update >&2 || die "apt-get update for $SUITE failed"

    for name in "${PACKAGES[@]}"; do
        resolved="$(resolve_package "$name")" || die "package $name not found in $SUITE"
        if [[ "$resolved" != "$name" ]]; then
            log "$name is called $resolved in $SUITE"
        fi
        log "  $resolved $(candidate_version "$resolved")"
        wanted+=("$resolved")
    done

    log "downloading ${#wanted[@]} packages"
    (cd "$WORK/debs" && papt apt-get -q download "${wanted[@]}") >&2 ||
        die "apt-get download failed"

    for deb in "$WORK"/debs/*.deb; do
        [[ -f "$deb" ]] || die "no .deb downloaded"
        log "unpacking $(basename -- "$deb")"
        dpkg -x "$deb" "$STAGE"
    done
    relativize_symlinks "$STAGE"
    ensure_dev_symlink "$STAGE"
}

install_stage() {
    if [[ -d "$PREFIX" ]] && rmdir -- "$PREFIX" 2>/dev/null; then
        :
    fi
    if [[ ! -e "$PREFIX" ]]; then
        mv -- "$STAGE" "$PREFIX"
    else
        cp -a -- "$STAGE"/. "$PREFIX"/
        rm -rf -- "$STAGE"
    fi
    STAGE=""
}

# ---------------------------------------------------------------------------
# Main
# ---------------------------------------------------------------------------

main() {
    local triplet libdir ld_so version d
    local -a libdirs=()
    triplet="$(multiarch_triplet)"

    mkdir -p -- "$PREFIX"
    PREFIX="$(cd -- "$PREFIX" && pwd -P)"

    if [[ "${EMBREE4_FORCE:-0}" != 1 ]] && prefix_complete "$PREFIX" "$triplet"; then
        log "Embree 4 already present in $PREFIX; skipping download"
    else
        command -v apt-get >/dev/null || die "apt-get not found"
        command -v dpkg >/dev/null || die "dpkg not found"
        trap cleanup EXIT
        WORK="$(mktemp -d "${TMPDIR:-/tmp}/fetch-embree4.XXXXXX")"
        # Stage next to the prefix so the final move is a rename.
        STAGE="$(mktemp -d "$(dirname -- "$PREFIX")/.embree4-stage.XXXXXX")"
        fetch_into_stage
        install_stage
        prefix_complete "$PREFIX" "$triplet" || die "prefix $PREFIX is incomplete after unpacking"
        log "Embree 4 unpacked into $PREFIX"
    fi

    # Fix up a prefix unpacked by an older run, too (cheap, idempotent).
    ensure_dev_symlink "$PREFIX"

    libdir="$(find_embree_lib_dir "$PREFIX")"
    ld_so="$(find_ld_so "$PREFIX" "$triplet")"
    version="$(awk '/#define RTC_VERSION_STRING/ { gsub(/"/, "", $3); print $3; exit }' \
        "$PREFIX/usr/include/embree4/rtcore_config.h" 2>/dev/null || true)"

    for d in "lib/$triplet" "usr/lib/$triplet" lib64 usr/lib64 lib usr/lib; do
        [[ -d "$PREFIX/$d" && ! -L "$PREFIX/$d" ]] || continue
        if compgen -G "$PREFIX/$d/*.so*" >/dev/null; then
            libdirs+=("$PREFIX/$d")
        fi
    done
    # The Embree folder first, whatever it is.
    local path="$libdir" x
    for x in "${libdirs[@]}"; do
        [[ "$x" == "$libdir" ]] || path+=":$x"
    done

    printf 'export EMBREE4_ROOT=%q\n' "$PREFIX"
    printf 'export EMBREE4_VERSION=%q\n' "${version:-unknown}"
    printf 'export EMBREE_INCLUDE_DIR=%q\n' "$PREFIX/usr/include"
    printf 'export EMBREE_LIB_DIR=%q\n' "$libdir"
    printf 'export EMBREE4_LD_SO=%q\n' "$ld_so"
    printf 'export EMBREE4_LIBRARY_PATH=%q\n' "$path"
}

main
