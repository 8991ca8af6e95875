/* argv for programs run under qemu with picolibc's semihosting crt0.
 *
 * That crt0 sets argv[0] to the fixed string "program-name" and splits qemu's
 * semihosting command line on spaces into argv[1..]; qemu's command line is
 * the -kernel image path followed by the words of -append. So a program run as
 *   qemu-system-riscv32 ... -kernel prog.elf -append "a.raw b.raw"
 * starts with argv = {"program-name", "prog.elf", "a.raw", "b.raw"}.
 * Linked with -Wl,--wrap=main, crt0's call to main lands here and the
 * program's own main gets argv = {"prog.elf", "a.raw", "b.raw"}, as it would
 * from a shell on the host. */

int __real_main(int argc, char **argv);
int __wrap_main(int argc, char **argv);

int __wrap_main(int argc, char **argv)
{
    if (argc >= 2) {
        return __real_main(argc - 1, argv + 1);
    }
    return __real_main(argc, argv);
}
