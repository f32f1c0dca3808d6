#!/usr/bin/env bash
# Flash and static RAM of a firmware ELF, from llvm-size's sections (used by .ci/run and
# stm32f405/e2e.sh): flash = vector table + text + rodata + the data image, static RAM = data + bss.
#
# Usage: size.sh ELF [RAM_DUMP RAM_BASE]. With a dump of the RAM taken after a run (QEMU's
# `pmemsave RAM_BASE SIZE RAM_DUMP`) of a firmware that painted its free RAM with 0x5AA5C33C at
# reset (stm32f405/src/stack.rs), also the peak stack: `_stack_start` minus the lowest word above
# `__sheap` that is no longer paint; and static RAM + peak stack against 64 KB.
set -euo pipefail
llvm_bin="$(rustc --print sysroot)/lib/rustlib/$(rustc -vV | sed -n 's/^host: //p')/bin"
"$llvm_bin/llvm-size" -A "$1" | awk '
  $1 == ".vector_table" || $1 == ".text" || $1 == ".rodata" { flash += $2 }
  $1 == ".data" { flash += $2; ram += $2 }
  $1 == ".bss" || $1 == ".uninit" { ram += $2 }
  END { printf "flash %d B (vector table + text + rodata + data image), static RAM %d B (data + bss; stack extra)\n", flash, ram }'
[ $# -ge 3 ] || exit 0
static=$("$llvm_bin/llvm-size" -A "$1" | awk '$1 == ".data" || $1 == ".bss" || $1 == ".uninit" { ram += $2 } END { print ram }')
symbol() { "$llvm_bin/llvm-nm" "$1" | awk -v name="$2" '$3 == name { print $1 }'; }
sheap=$((16#$(symbol "$1" __sheap)))
top=$((16#$(symbol "$1" _stack_start)))
base=$(($3))
# The first word from __sheap up that is not paint: the lowest the stack reached.
words=$(od -An -v -tx4 -w4 -j $((sheap - base)) -N $((top - sheap)) "$2" | awk '$1 != "5aa5c33c" && !found { found = NR } END { print found }')
[ -n "$words" ] || { echo "size.sh: no stack found in $2 (not painted?)"; exit 1; }
peak=$((top - (sheap + 4 * (words - 1))))
[ "$peak" -lt $((top - sheap)) ] || { echo "size.sh: the stack overwrote all the paint"; exit 1; }
total=$((static + peak))
echo "RAM: static $static B + peak stack $peak B = $total B of 65536 B (64 KB; painted region: $((top - sheap)) B)"
