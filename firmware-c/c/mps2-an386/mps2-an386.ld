/* QEMU mps2-an386: everything in ZBT SSRAM1 (4 MiB at 0), which QEMU loads
 * the ELF into; the stack at its top, the heap (newlib's sbrk) after `end`. */
MEMORY
{
  RAM : ORIGIN = 0x00000000, LENGTH = 4M
}
ENTRY(reset_handler)
SECTIONS
{
  .vectors : { KEEP(*(.vectors)) } > RAM
  .text : { *(.text .text.*) *(.glue_7 .glue_7t) KEEP(*(.init)) KEEP(*(.fini)) } > RAM
  .ARM.exidx : { *(.ARM.exidx .ARM.exidx.*) } > RAM
  .rodata : { *(.rodata .rodata.*) } > RAM
  .init_array : { PROVIDE_HIDDEN(__init_array_start = .); KEEP(*(.init_array*)) PROVIDE_HIDDEN(__init_array_end = .); } > RAM
  .fini_array : { PROVIDE_HIDDEN(__fini_array_start = .); KEEP(*(.fini_array*)) PROVIDE_HIDDEN(__fini_array_end = .); } > RAM
  .preinit_array : { PROVIDE_HIDDEN(__preinit_array_start = .); KEEP(*(.preinit_array*)) PROVIDE_HIDDEN(__preinit_array_end = .); } > RAM
  .data : { *(.data .data.*) } > RAM
  .bss (NOLOAD) : { __bss_start__ = .; *(.bss .bss.*) *(COMMON) . = ALIGN(8); __bss_end__ = .; } > RAM
  end = .;
  __end__ = .;
  _end = .;
  __stack_top = ORIGIN(RAM) + LENGTH(RAM);
}
