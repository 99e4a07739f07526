#!/bin/busybox sh
# PID 1 of the tether-vcan guest (packed as /init into the initramfs by run.sh).
#
# It loads the virtio/9p/CAN modules listed in /modules.order, mounts the host's
# whole file system (shared by qemu as mount tag "host") on /host, creates vcan0
# and vcan1, then runs the job that run.sh wrote on the host:
#   $JOB/job.sh    the command, its working directory and environment (bash)
# and writes back, all on the shared file system:
#   $JOB/stdout, $JOB/stderr   the command's output (run.sh streams them live)
#   $JOB/status                its exit status (written last; run.sh's verdict)
#   $JOB/guest-error           why the guest could not run the job, if it could not
# JOB arrives on the kernel command line as tether_job=/abs/path.
# Everything here is busybox; $JOB/guest-uptime gets the uptime at each stage.

PATH=/bin:/sbin:/usr/bin:/usr/sbin
export PATH

/bin/busybox mkdir -p /bin /sbin /usr/bin /usr/sbin /proc /sys /dev /host /tmp
/bin/busybox --install -s

mount -t proc proc /proc
mount -t sysfs sysfs /sys
mount -t devtmpfs devtmpfs /dev 2>/dev/null

JOB=
CACHE_MODE=loose
for word in $(cat /proc/cmdline); do
	case "$word" in
	tether_job=*) JOB="${word#tether_job=}" ;;
	tether_9p_cache=*) CACHE_MODE="${word#tether_9p_cache=}" ;;
	esac
done
HJOB="/host$JOB"

say() { echo "tether-vcan-guest: $*"; }
STAMPS=
stamp() { STAMPS="$STAMPS$1 $(cut -d' ' -f1 /proc/uptime)
"; }
stamp init

# Report why we stop, where run.sh will find it if the share is mounted, then power off.
fail() {
	say "FATAL: $*"
	if [ -n "$JOB" ] && [ -d "$HJOB" ]; then
		echo "$*" >"$HJOB/guest-error"
		sync
	fi
	poweroff -f
}

[ -n "$JOB" ] || fail "no tether_job= on the kernel command line"

while read -r mod; do
	[ -n "$mod" ] || continue
	insmod "/lib/modules/$mod" || fail "insmod $mod failed"
done </modules.order
stamp modules

# The host's file system with the guest's page cache on (cache=loose): exec and reads are
# several times faster than uncached 9p; writes reach the host at the sync below.
mount -t 9p -o trans=virtio,version=9p2000.L,msize=262144,cache="$CACHE_MODE" host /host ||
	fail "cannot mount the host file system over 9p"
[ -d "$HJOB" ] || fail "job directory $JOB not visible through 9p"
# The job directory uncached on top, so run.sh sees stdout/stderr/status as they are written.
mount -t 9p -o trans=virtio,version=9p2000.L,msize=262144 job "$HJOB" ||
	fail "cannot mount the job directory over 9p"
stamp 9p

mount --bind /proc /host/proc || fail "bind /proc"
mount --bind /sys /host/sys || fail "bind /sys"
mount --bind /dev /host/dev || fail "bind /dev"
mkdir -p /host/dev/pts /host/dev/shm
mount -t devpts devpts /host/dev/pts 2>/dev/null
mount -t tmpfs -o mode=1777 tmpfs /host/dev/shm 2>/dev/null

ip link set lo up || fail "cannot bring up lo"
for ifc in vcan0 vcan1; do
	ip link add dev "$ifc" type vcan || fail "cannot create $ifc"
	# mtu 72 = CANFD_MTU: without it the interface takes classic frames only.
	ip link set dev "$ifc" mtu 72 up || fail "cannot set mtu 72 and bring up $ifc"
done
# Socket receive queues: every process here (host, tether-sim, candump, canbusload, the
# python readers) shares the one emulated vCPU, and a reader that waits for it while frames
# arrive overflows the default ~200 kB queue (a few hundred frames); candump did in CI.
# 8 MiB by default for every socket, 32 MiB allowed (candump -r asks for that).
echo 8388608 >/proc/sys/net/core/rmem_default || fail "cannot set net.core.rmem_default"
echo 33554432 >/proc/sys/net/core/rmem_max || fail "cannot set net.core.rmem_max"
stamp vcan-up
printf '%s' "$STAMPS" >"$HJOB/guest-uptime"

chroot /host /bin/bash "$JOB/job.sh" </dev/null >"$HJOB/stdout" 2>"$HJOB/stderr"
rc=$?

echo "$rc" >"$HJOB/status.tmp" && mv "$HJOB/status.tmp" "$HJOB/status"
sync
umount /host/dev/shm /host/dev/pts /host/dev /host/sys /host/proc 2>/dev/null
umount /host 2>/dev/null
poweroff -f
