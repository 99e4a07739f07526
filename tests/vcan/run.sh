#!/usr/bin/env bash
# tests/vcan/run.sh CMD [ARGS...]
#
# Runs CMD where network interfaces vcan0 and vcan1 exist and are up (mtu 72, so
# CAN FD frames work), passing CMD's stdout, stderr and exit status through.
#   - natively when this kernel has vcan (or vcan0/vcan1 already exist and are up);
#   - otherwise in a small qemu (TCG) VM that shares the host's whole file system
#     over 9p and chroots into it, so CMD sees the host's binaries and files.
# CMD gets TETHER_VCAN=1 and TETHER_VCAN_MODE=native|vm. See README.md beside this file.
#
# run.sh's own failures exit 125; hitting TETHER_VCAN_TIMEOUT exits 124.
set -euo pipefail

PROG=tests/vcan/run.sh
HERE=$(cd -- "$(dirname -- "${BASH_SOURCE[0]}")" && pwd)
GUEST_INIT="$HERE/guest-init.sh"

TIMEOUT_S=${TETHER_VCAN_TIMEOUT:-1800}
USE=${TETHER_VCAN_USE:-auto}
MEM=${TETHER_VCAN_MEM:-3072}
# 1 vCPU: with 2, MTTCG's cross-vCPU wake-ups made frame round trips ~10x slower here.
SMP=${TETHER_VCAN_SMP:-1}
# No AVX, AVX2, AVX-512 or FMA in the guest CPU: glibc then picks its SSE2 string and math
# routines, which TCG runs about twice as fast as the AVX ones (the simulator's memcpy-heavy
# steps): both rigs went from 0.4x to 1.1x real time in the VM (rtf bench). The drive
# simulation's own arithmetic uses neither (baseline x86-64, libm crate), so its results are
# the same bits as on the host.
CPU=${TETHER_VCAN_QEMU_CPU:-max,-avx,-avx2,-avx512f,-fma}
# tcg (software emulation, ~25x slower floating point) unless asked for kvm: on our
# machines /dev/kvm opens but the guest kernel dies of "emulation failure" at boot, so
# auto means tcg. The guest sees TETHER_VCAN_ACCEL.
ACCEL=${TETHER_VCAN_ACCEL:-auto}
VERBOSE=${TETHER_VCAN_VERBOSE:-0}
QUIET=${TETHER_VCAN_QUIET:-0}
KARGS=${TETHER_VCAN_KERNEL_ARGS:-quiet}
P9CACHE=${TETHER_VCAN_9P_CACHE:-loose}
CACHE=${TETHER_VCAN_CACHE:-${XDG_CACHE_HOME:-${HOME:-/root}/.cache}/tether-vcan}

# Debian package -> a file that proves it is installed and usable.
VM_PACKAGES=(
	"qemu-system-x86:qemu-system-x86_64"
	"busybox-static:/bin/busybox"
	"cpio:cpio"
	"kmod:depmod"
	"iproute2:ip"
	"can-utils:candump"
	"xz-utils:xz"
)
# Modules the guest must load (dependencies are added by modprobe --show-depends).
REQUIRED_MODULES=(virtio_pci 9pnet_virtio 9p can can_raw vcan)
OPTIONAL_MODULES=(can_dev can_bcm can_gw can_isotp vxcan)
# Environment variables carried into the VM (plus every TETHER_* and TETHER_VCAN_PASS_ENV).
PASS_ENV=(PATH HOME USER LOGNAME SHELL LANG LC_ALL TZ TMPDIR CI NO_COLOR
	CARGO_TARGET_DIR CARGO_HOME RUSTUP_HOME RUST_BACKTRACE RUST_LOG RUST_LOG_STYLE
	RUST_TEST_THREADS RUST_MIN_STACK PYTHONPATH PYTHONUNBUFFERED PYTHONDONTWRITEBYTECODE
	VIRTUAL_ENV PYENV_ROOT PYENV_VERSION)

msg() { printf '%s: %s\n' "$PROG" "$*" >&2; }
verbose() { if [ "$VERBOSE" = 1 ]; then msg "$@"; fi; }
die() {
	msg "error: $*"
	exit 125
}
now() { date +%s.%N; }
elapsed() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.1f", b - a }'; }

usage() {
	cat >&2 <<EOF
usage: $PROG CMD [ARGS...]
Runs CMD with vcan0 and vcan1 up (natively, or in a qemu VM when this kernel has no CAN).
Environment: TETHER_VCAN_USE=auto|native|vm  TETHER_VCAN_TIMEOUT=seconds (default 1800)
  TETHER_VCAN_MEM=MiB (3072)  TETHER_VCAN_SMP=n (1)  TETHER_VCAN_PASS_ENV="VAR ..."
  TETHER_VCAN_ACCEL=auto|kvm|tcg
  TETHER_VCAN_VERBOSE=1  TETHER_VCAN_QUIET=1  TETHER_VCAN_CACHE=dir
EOF
	exit 125
}

[ $# -ge 1 ] || usage
case "$1" in -h | --help) usage ;; esac
case "$TIMEOUT_S" in '' | *[!0-9]*) die "TETHER_VCAN_TIMEOUT must be whole seconds, got '$TIMEOUT_S'" ;; esac
[ "$TIMEOUT_S" -gt 0 ] || die "TETHER_VCAN_TIMEOUT must be > 0"

is_root() { [ "$(id -u)" = 0 ]; }

# --- native ---------------------------------------------------------------

# True when $1 exists, is a vcan and is administratively up.
vcan_up() {
	local line
	command -v ip >/dev/null 2>&1 || return 1
	line=$(ip -details -o link show dev "$1" 2>/dev/null) || return 1
	[[ $line == *" vcan "* || $line == *" vcan" ]] || return 1
	[[ $line == *"<"*UP*">"* ]]
}

# Creates and brings up vcan0/vcan1 on this kernel. Says why not when it cannot.
native_setup() {
	local ifc out
	command -v ip >/dev/null 2>&1 || {
		NATIVE_WHY="no 'ip' command (iproute2)"
		return 1
	}
	if command -v modprobe >/dev/null 2>&1; then modprobe vcan 2>/dev/null || true; fi
	for ifc in vcan0 vcan1; do
		if ! ip link show dev "$ifc" >/dev/null 2>&1; then
			if ! out=$(ip link add dev "$ifc" type vcan 2>&1); then
				NATIVE_WHY="'ip link add dev $ifc type vcan' says: ${out:-failed}"
				return 1
			fi
		fi
		ip link set dev "$ifc" mtu 72 2>/dev/null || msg "warning: cannot set mtu 72 on $ifc (CAN FD frames will fail)"
		if ! out=$(ip link set dev "$ifc" up 2>&1); then
			NATIVE_WHY="'ip link set dev $ifc up' says: $out"
			return 1
		fi
	done
	vcan_up vcan0 && vcan_up vcan1
}

run_native() {
	local mode=native rc=0 tflags=()
	# Nested call inside the VM: keep saying vm.
	if [ "${TETHER_VCAN:-}" = 1 ] && [ "${TETHER_VCAN_MODE:-}" = vm ]; then mode=vm; fi
	export TETHER_VCAN=1 TETHER_VCAN_MODE=$mode
	verbose "native: vcan0 and vcan1 are up; running $*"
	if [ -t 0 ]; then tflags=(--foreground); fi
	timeout "${tflags[@]}" -k 10 "$TIMEOUT_S" "$@" || rc=$?
	if [ "$rc" = 124 ]; then msg "error: CMD did not finish within TETHER_VCAN_TIMEOUT=${TIMEOUT_S}s; killed it"; fi
	exit "$rc"
}

# --- packages -------------------------------------------------------------

APT_UPDATED=0
apt_update_once() {
	[ "$APT_UPDATED" = 0 ] || return 0
	msg "apt-get update (something needed is missing)"
	apt-get -o DPkg::Lock::Timeout=600 -qq update >&2 || die "apt-get update failed"
	APT_UPDATED=1
}

pkg_ok() {
	local pkg=${1%%:*} probe=${1#*:}
	[ "$(dpkg-query -W -f='${db:Status-Abbrev}' "$pkg" 2>/dev/null)" = "ii " ] || return 1
	if [[ $probe == /* ]]; then [ -x "$probe" ]; else command -v "$probe" >/dev/null 2>&1; fi
}

ensure_packages() {
	local entry missing=()
	for entry in "${VM_PACKAGES[@]}"; do pkg_ok "$entry" || missing+=("${entry%%:*}"); done
	[ ${#missing[@]} -eq 0 ] && return 0
	command -v apt-get >/dev/null 2>&1 || die "needs Debian packages ${missing[*]} and there is no apt-get here; install them yourself"
	is_root || die "needs Debian packages ${missing[*]}; installing them needs root (sudo apt-get install ${missing[*]})"
	apt_update_once
	msg "apt-get install ${missing[*]}"
	DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=600 -q -y \
		--no-install-recommends install "${missing[@]}" >&2 ||
		die "apt-get install ${missing[*]} failed"
	for entry in "${VM_PACKAGES[@]}"; do pkg_ok "$entry" || die "package ${entry%%:*} installed but ${entry#*:} is not usable"; done
}

# --- kernel and initramfs (cached) ----------------------------------------

# Prints the name of the kernel image package linux-image-amd64 points at.
kernel_package() {
	local dep
	if [ -n "${TETHER_VCAN_KERNEL_PKG:-}" ]; then
		echo "$TETHER_VCAN_KERNEL_PKG"
		return
	fi
	dep=$(apt-cache show --no-all-versions linux-image-amd64 2>/dev/null | sed -n 's/^Depends: //p' | head -n1)
	if [ -z "$dep" ]; then
		apt_update_once
		dep=$(apt-cache show --no-all-versions linux-image-amd64 2>/dev/null | sed -n 's/^Depends: //p' | head -n1)
	fi
	dep=$(sed 's/[,|]/\n/g' <<<"$dep" | sed 's/^ *//; s/ .*//' | grep -m1 '^linux-image-' || true)
	[ -n "$dep" ] || die "apt knows no linux-image-amd64 (or it depends on no linux-image-*); cannot get a guest kernel"
	echo "$dep"
}

# Writes the uncompressed ELF vmlinux inside bzImage $1 to $2 when it has a PVH entry
# note: qemu then boots it directly, which saves ~3 s of in-guest decompression under TCG.
extract_pvh_vmlinux() {
	local bz=$1 out=$2 magic tool off
	for magic in '\xfd7zXZ\x00:xz -dc' '\x1f\x8b\x08:gzip -dc' '\x28\xb5\x2f\xfd:zstd -qdc' \
		'\x02\x21\x4c\x18:lz4 -dc' '\x89\x4c\x5a:lzop -dc' 'BZh:bzip2 -dc'; do
		tool=${magic#*:}
		magic=${magic%%:*}
		command -v "${tool%% *}" >/dev/null 2>&1 || continue
		for off in $(LC_ALL=C grep -obUaP "$magic" "$bz" 2>/dev/null | cut -d: -f1 | head -n 5); do
			tail -c +$((off + 1)) "$bz" | $tool >"$out.tmp" 2>/dev/null || true
			if [ "$(head -c 4 "$out.tmp" | od -An -tx1 | tr -d ' \n')" = 7f454c46 ] &&
				LC_ALL=C grep -qaP '\x04\x00\x00\x00[\x04\x08]\x00\x00\x00\x12\x00\x00\x00Xen\x00' "$out.tmp"; then
				mv "$out.tmp" "$out"
				return 0
			fi
		done
	done
	rm -f "$out.tmp"
	return 1
}

# Sets KIMAGE to what qemu boots: the PVH vmlinux if there is one, else the bzImage.
choose_kernel_image() {
	if [ ! -f "$KDIR/vmlinux" ] && [ ! -f "$KDIR/vmlinux.none" ]; then
		extract_pvh_vmlinux "$KDIR/vmlinuz" "$KDIR/vmlinux" || : >"$KDIR/vmlinux.none"
	fi
	KIMAGE="$KDIR/vmlinuz"
	if [ -f "$KDIR/vmlinux" ] && [ "${TETHER_VCAN_PVH:-1}" = 1 ]; then KIMAGE="$KDIR/vmlinux"; fi
}

# Sets KDIR to a cached kernel dir: vmlinuz, modules/*.ko, modules.order, kver.
prepare_kernel() {
	local pkg ver key tmp root kver moddir m line ko base out
	KDIR=$(find "$CACHE/kernel" -mindepth 2 -maxdepth 2 -name complete -printf '%h\n' 2>/dev/null | sort -V | tail -n1 || true)
	if [ -n "$KDIR" ] && [ -z "${TETHER_VCAN_KERNEL_PKG:-}" ]; then return 0; fi

	pkg=$(kernel_package)
	ver=$(apt-cache show --no-all-versions "$pkg" 2>/dev/null | sed -n 's/^Version: //p' | head -n1)
	key="${pkg#linux-image-}_${ver:-unknown}"
	KDIR="$CACHE/kernel/$key"
	[ -f "$KDIR/complete" ] && return 0

	msg "fetching guest kernel $pkg $ver (once; cached in $CACHE)"
	mkdir -p "$CACHE/kernel"
	tmp=$(mktemp -d "$CACHE/kernel/.tmp.XXXXXX")
	(cd "$tmp" && apt-get -q -o APT::Sandbox::User=root download "$pkg" >&2) || die "apt-get download $pkg failed"
	root="$tmp/root"
	dpkg-deb -x "$tmp"/*.deb "$root" || die "dpkg-deb -x of $pkg failed"
	rm -f "$tmp"/*.deb
	# usr-merged packages keep modules in usr/lib/modules; depmod -b wants lib/modules.
	if [ ! -d "$root/lib/modules" ] && [ -d "$root/usr/lib/modules" ]; then ln -s usr/lib "$root/lib"; fi
	kver=$(find "$root/lib/modules/" -mindepth 1 -maxdepth 1 -type d -printf '%f\n' 2>/dev/null | head -n1)
	[ -n "$kver" ] || die "$pkg has no lib/modules/<version>"
	moddir="$root/lib/modules/$kver"
	find "$moddir" -name 'vcan.ko*' | grep -q . || die "kernel package $pkg lacks vcan.ko; cannot make vcan in the guest"
	local vmlinuz="$root/boot/vmlinuz-$kver"
	[ -f "$vmlinuz" ] || vmlinuz=$(find "$root/boot" "$moddir" -maxdepth 1 -name 'vmlinuz*' | head -n1)
	[ -f "$vmlinuz" ] || die "$pkg has no vmlinuz"
	depmod -b "$root" "$kver" || die "depmod -b failed for $kver"

	mkdir -p "$tmp/out/modules"
	: >"$tmp/out/modules.order"
	for m in "${REQUIRED_MODULES[@]}" "${OPTIONAL_MODULES[@]}"; do
		if ! out=$(modprobe -d "$root" -S "$kver" --show-depends "$m" 2>&1); then
			case " ${REQUIRED_MODULES[*]} " in
			*" $m "*) die "kernel $kver has no module $m ($out)" ;;
			*) continue ;;
			esac
		fi
		while read -r line; do
			case "$line" in insmod\ *) ;; *) continue ;; esac # "builtin x" needs nothing
			ko=${line#insmod }
			ko=${ko%% *}
			base=$(basename "$ko")
			base=${base%.xz}
			base=${base%.zst}
			base=${base%.gz}
			grep -qxF "$base" "$tmp/out/modules.order" && continue
			case "$ko" in
			*.xz) xz -dc "$ko" >"$tmp/out/modules/$base" ;;
			*.zst) zstd -qdc "$ko" >"$tmp/out/modules/$base" ;;
			*.gz) gzip -dc "$ko" >"$tmp/out/modules/$base" ;;
			*) cp "$ko" "$tmp/out/modules/$base" ;;
			esac || die "cannot unpack module $ko"
			echo "$base" >>"$tmp/out/modules.order"
		done <<<"$out"
	done
	cp "$vmlinuz" "$tmp/out/vmlinuz"
	echo "$kver" >"$tmp/out/kver"
	echo "$pkg $ver" >"$tmp/out/package"
	rm -rf "$root"
	rm -rf "$KDIR"
	mv "$tmp/out" "$KDIR"
	rm -rf "$tmp"
	touch "$KDIR/complete"
	verbose "kernel $kver cached in $KDIR ($(wc -l <"$KDIR/modules.order") modules)"
}

# Sets INITRD to a cached initramfs for KDIR, keyed by the init script, modules and busybox.
prepare_initramfs() {
	local hash stage tmp
	hash=$(cat "$GUEST_INIT" "$KDIR/modules.order" /bin/busybox | sha256sum | cut -c1-16)
	INITRD="$KDIR/initramfs-$hash.cpio"
	[ -f "$INITRD" ] && return 0
	verbose "building initramfs $INITRD"
	stage=$(mktemp -d "$KDIR/.stage.XXXXXX")
	mkdir -p "$stage"/{bin,sbin,usr/bin,usr/sbin,proc,sys,dev,host,tmp,lib/modules}
	cp /bin/busybox "$stage/bin/busybox"
	cp "$GUEST_INIT" "$stage/init"
	chmod 755 "$stage/init" "$stage/bin/busybox"
	cp "$KDIR"/modules/*.ko "$stage/lib/modules/"
	cp "$KDIR/modules.order" "$stage/modules.order"
	mknod "$stage/dev/console" c 5 1 2>/dev/null || true
	tmp="$INITRD.tmp.$$"
	(cd "$stage" && find . -print0 | cpio --null -o -H newc --quiet) >"$tmp" || die "cpio failed"
	rm -rf "$stage"
	find "$KDIR" -maxdepth 1 -name 'initramfs-*.cpio' -delete
	mv "$tmp" "$INITRD"
}

# --- the VM ---------------------------------------------------------------

# Writes $JOB/job.sh: cd, environment, exec CMD, each value quoted for bash.
write_job() {
	local v cwd
	cwd=$(pwd -P)
	{
		echo "# written by $PROG; run by bash inside the guest's chroot"
		printf ': >%q\n' "$JOB/started"
		printf 'cd -- %q || { echo %q >&2; exit 125; }\n' "$cwd" "$PROG: cannot cd to $cwd in the VM"
		for v in "${PASS_ENV[@]}" ${TETHER_VCAN_PASS_ENV:-} $(compgen -e | grep '^TETHER_' || true); do
			[[ $v =~ ^[A-Za-z_][A-Za-z0-9_]*$ ]] || continue
			case "$v" in TETHER_VCAN | TETHER_VCAN_MODE | TETHER_VCAN_ACCEL) continue ;; esac
			if [ -n "${!v+x}" ]; then printf 'export %s=%q\n' "$v" "${!v}"; fi
		done
		echo "export TETHER_VCAN=1 TETHER_VCAN_MODE=vm TETHER_VCAN_ACCEL=$ACCEL"
		printf 'exec'
		printf ' %q' "$@"
		printf '\n'
	} >"$JOB/job.sh"
}

QEMU_PID=
TAIL_PIDS=()
cleanup() {
	if [ -n "$QEMU_PID" ]; then kill "$QEMU_PID" 2>/dev/null || true; fi
	for p in "${TAIL_PIDS[@]}"; do kill "$p" 2>/dev/null || true; done
	if [ -n "${JOB:-}" ] && [ "${TETHER_VCAN_KEEP_JOB:-0}" != 1 ]; then rm -rf "$JOB"; fi
}

show_console() {
	msg "last lines of the guest console ($1):"
	tail -n 40 "$JOB/console.log" >&2 || true
}

run_vm() {
	case "$ACCEL" in
	auto) ACCEL=tcg ;;
	kvm | tcg) ;;
	*) die "TETHER_VCAN_ACCEL=$ACCEL: expected auto, kvm or tcg" ;;
	esac
	local cpu=$CPU
	if [ "$ACCEL" = kvm ] && [ "${CPU%%,*}" = max ]; then cpu=host; fi
	msg "qemu accelerator: $ACCEL"
	local t0 t1 rc qrc boot_s run_s
	# passthrough keeps the guest's file ownership, which only root may set; "none" ignores it.
	local secmodel=passthrough
	is_root || secmodel=none
	ensure_packages
	[ -f "$GUEST_INIT" ] || die "missing $GUEST_INIT"
	mkdir -p "$CACHE" || die "cannot create cache dir $CACHE"
	exec 9>"$CACHE/.lock"
	flock 9 || die "cannot lock $CACHE/.lock"
	prepare_kernel
	choose_kernel_image
	prepare_initramfs
	flock -u 9
	exec 9>&-

	JOB=$(mktemp -d "${TMPDIR:-/tmp}/tether-vcan.XXXXXX")
	JOB=$(cd "$JOB" && pwd -P)
	[[ $JOB =~ ^/[A-Za-z0-9._/-]+$ ]] || die "job dir '$JOB' has characters the kernel command line cannot carry; set TMPDIR"
	trap cleanup EXIT
	trap 'exit 130' INT
	trap 'exit 143' TERM
	: >"$JOB/stdout"
	: >"$JOB/stderr"
	write_job "$@"

	t0=$(now)
	: >"$JOB/console.log"
	# No NIC: the guest needs no network. Console and qemu's own messages go to console.log.
	timeout -k 10 "$TIMEOUT_S" qemu-system-x86_64 \
		-accel "$ACCEL" -cpu "$cpu" -smp "$SMP" -m "$MEM" \
		-nodefaults -no-user-config -display none -nic none -no-reboot \
		-serial stdio -monitor none \
		-kernel "$KIMAGE" -initrd "$INITRD" \
		-append "console=ttyS0 panic=-1 $KARGS tether_job=$JOB tether_9p_cache=$P9CACHE" \
		-virtfs local,path=/,mount_tag=host,security_model=$secmodel,multidevs=remap \
		-virtfs local,path="$JOB",mount_tag=job,security_model=$secmodel \
		</dev/null >"$JOB/console.log" 2>&1 &
	QEMU_PID=$!
	# --pid: each tail does a last read after qemu exits, then stops.
	tail -s 0.2 --pid="$QEMU_PID" -c +1 -f "$JOB/stdout" &
	TAIL_PIDS+=($!)
	tail -s 0.2 --pid="$QEMU_PID" -c +1 -f "$JOB/stderr" >&2 &
	TAIL_PIDS+=($!)
	if [ "$VERBOSE" = 1 ]; then
		tail -s 0.2 --pid="$QEMU_PID" -c +1 -f "$JOB/console.log" >&2 &
		TAIL_PIDS+=($!)
	fi
	# The host's own clock says when CMD started (the guest's clock is only second-exact).
	(while [ ! -e "$JOB/started" ] && kill -0 "$QEMU_PID" 2>/dev/null; do sleep 0.05; done
		date +%s.%N >"$JOB/host-started") &
	TAIL_PIDS+=($!)
	qrc=0
	wait "$QEMU_PID" || qrc=$?
	QEMU_PID=
	t1=$(now)
	# The guest's writes reached the host before qemu exited.
	wait "${TAIL_PIDS[@]}" 2>/dev/null || true
	TAIL_PIDS=()

	if [ "$qrc" = 124 ] || [ "$qrc" = 137 ]; then
		show_console "timeout"
		msg "error: VM did not finish within TETHER_VCAN_TIMEOUT=${TIMEOUT_S}s; killed qemu"
		exit 124
	fi
	if [ -f "$JOB/guest-error" ]; then
		show_console "guest error"
		die "the guest could not run CMD: $(cat "$JOB/guest-error")"
	fi
	if [ ! -f "$JOB/status" ]; then
		show_console "no status"
		die "the VM stopped (qemu exit $qrc) without reporting CMD's exit status"
	fi
	rc=$(cat "$JOB/status")
	case "$rc" in '' | *[!0-9]*) die "bad exit status '$rc' from the guest" ;; esac
	if [ "$QUIET" != 1 ]; then
		boot_s=$(awk -v a="$t0" -v f="$JOB/host-started" 'BEGIN { getline b <f; if (b) printf "%.1f", b - a; else print "?" }')
		run_s=$(awk -v a="$t0" -v f="$JOB/host-started" -v e="$t1" 'BEGIN { getline b <f; if (b) printf "%.1f", e - b; else print "?" }')
		msg "vm: boot-to-CMD ${boot_s}s, CMD+shutdown ${run_s}s, total $(elapsed "$t0" "$t1")s, exit $rc"
	fi
	exit "$rc"
}

# --- choose ---------------------------------------------------------------

NATIVE_WHY=
case "$USE" in
auto | native)
	if vcan_up vcan0 && vcan_up vcan1; then run_native "$@"; fi
	if is_root; then
		if native_setup; then run_native "$@"; fi
	else
		NATIVE_WHY="vcan0/vcan1 are not up and creating them needs root (see tests/vcan/README.md)"
	fi
	[ "$USE" = native ] && die "TETHER_VCAN_USE=native but native vcan is unavailable: $NATIVE_WHY"
	verbose "no native vcan ($NATIVE_WHY); using a qemu VM"
	run_vm "$@"
	;;
vm) run_vm "$@" ;;
*) die "TETHER_VCAN_USE must be auto, native or vm, got '$USE'" ;;
esac
