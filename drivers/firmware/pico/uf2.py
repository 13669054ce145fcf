#!/usr/bin/env python3
"""Writes an RP2040 ELF image as UF2 (the Pico's drag-and-drop format):
each loadable segment's bytes in 256-byte blocks, family RP2040.
Usage: uf2.py IMAGE.elf OUT.uf2"""
import struct
import sys

MAGIC0, MAGIC1, MAGIC_END = 0x0A324655, 0x9E5D5157, 0x0AB16F30
FLAG_FAMILY = 0x00002000
RP2040 = 0xE48BFF56
PAYLOAD = 256


def segments(elf):
    """(physical address, bytes) of each PT_LOAD segment with file data."""
    if elf[:4] != b"\x7fELF" or elf[4] != 1 or elf[5] != 1:
        raise SystemExit("uf2.py: expected a 32-bit little-endian ELF image")
    phoff, = struct.unpack_from("<I", elf, 28)
    phentsize, phnum = struct.unpack_from("<HH", elf, 42)
    for i in range(phnum):
        p_type, offset, _vaddr, paddr, filesz = struct.unpack_from("<IIIII", elf, phoff + i * phentsize)
        if p_type == 1 and filesz:
            yield paddr, elf[offset:offset + filesz]


def blocks(elf):
    """The image's 256-byte pieces in flash (XIP) space."""
    for addr, data in segments(elf):
        if not 0x10000000 <= addr < 0x11000000:
            raise SystemExit(f"uf2.py: a segment at {addr:#x} is outside the Pico's flash (0x10000000)")
        for at in range(0, len(data), PAYLOAD):
            yield addr + at, data[at:at + PAYLOAD]


def main():
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    with open(sys.argv[1], "rb") as f:
        pieces = list(blocks(f.read()))
    with open(sys.argv[2], "wb") as out:
        for n, (addr, data) in enumerate(pieces):
            head = struct.pack("<8I", MAGIC0, MAGIC1, FLAG_FAMILY, addr, PAYLOAD, n, len(pieces), RP2040)
            out.write(head + data.ljust(476, b"\0") + struct.pack("<I", MAGIC_END))
    print(f"{sys.argv[2]}: {len(pieces)} blocks of UF2 for the RP2040")


main()
