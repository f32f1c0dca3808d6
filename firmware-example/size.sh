#!/usr/bin/env bash
# Flash and static RAM of a firmware ELF, from llvm-size's sections (used by .ci/run and
# stm32f405/e2e.sh): flash = vector table + text + rodata + the data image, static RAM = data + bss.
set -euo pipefail
llvm_bin="$(rustc --print sysroot)/lib/rustlib/$(rustc -vV | sed -n 's/^host: //p')/bin"
"$llvm_bin/llvm-size" -A "$1" | awk '
  $1 == ".vector_table" || $1 == ".text" || $1 == ".rodata" { flash += $2 }
  $1 == ".data" { flash += $2; ram += $2 }
  $1 == ".bss" || $1 == ".uninit" { ram += $2 }
  END { printf "flash %d B (vector table + text + rodata + data image), static RAM %d B (data + bss; stack extra)\n", flash, ram }'
