/* STM32F405 (QEMU netduinoplus2): 1 MB flash at 0x0800_0000 (aliased at 0x0, where the core
   boots from), 128 KB SRAM at 0x2000_0000. The 64 KB CCM at 0x1000_0000 is not used. */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 1M
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
}
