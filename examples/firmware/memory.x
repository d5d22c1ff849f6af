/* Arm MPS2 boards as QEMU models them (mps2-an500 Cortex-M7, mps2-an386 Cortex-M4,
   mps2-an385 Cortex-M3 for the thumbv6m build): 4 MiB of code memory at 0x0 and 4 MiB of
   SRAM at 0x20000000 (../../shared/docs/embedded.md). */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
