/* Arm MPS2 boards (mps2-an500 Cortex-M7, mps2-an385 Cortex-M3, QEMU's models of them):
   4 MiB of code memory at 0x0 and 4 MiB of SRAM at 0x20000000. The micro:bit (Cortex-M0)
   is smaller (256 KiB / 16 KiB); the flash figures of scripts/check-generated-targets.sh
   are measured against the filter's own budget, not against this map. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
