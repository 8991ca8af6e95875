/* argv and environment for programs run under qemu with picolibc's
 * semihosting crt0.
 *
 * That crt0 sets argv[0] to the fixed string "program-name" and splits qemu's
 * semihosting command line on spaces into argv[1..]; qemu's command line is
 * the -kernel image path followed by the words of -append. There is no
 * environment. So a program run as
 *   qemu-system-riscv32 ... -kernel prog.elf -append "GAPC_JOB_LOG=- a.raw b.raw"
 * starts with argv = {"program-name", "prog.elf", "GAPC_JOB_LOG=-", "a.raw", "b.raw"}.
 * Linked with -Wl,--wrap=main, crt0's call to main lands here: the words
 * after the image path that look like NAME=VALUE become environment variables
 * (setenv), as `env` would do, and the program's own main gets
 * argv = {"prog.elf", "a.raw", "b.raw"}, as it would from a shell on the host. */

#define _POSIX_C_SOURCE 200112L /* setenv */
#include <stdlib.h>
#include <string.h>

int __real_main(int argc, char **argv);
int __wrap_main(int argc, char **argv);

/* Length of NAME in "NAME=VALUE" (NAME a C identifier), or 0. */
static size_t env_name_length(const char *word)
{
    size_t n = 0;
    while (word[n] == '_' || (word[n] >= 'A' && word[n] <= 'Z') || (word[n] >= 'a' && word[n] <= 'z') ||
           (n > 0 && word[n] >= '0' && word[n] <= '9')) {
        n++;
    }
    return n > 0 && word[n] == '=' ? n : 0;
}

int __wrap_main(int argc, char **argv)
{
    if (argc < 2) {
        return __real_main(argc, argv);
    }
    int first = 2; /* argv[1] is the image path */
    for (; first < argc; first++) {
        size_t n = env_name_length(argv[first]);
        if (n == 0) {
            break;
        }
        argv[first][n] = '\0';
        int failed = setenv(argv[first], argv[first] + n + 1, 1);
        argv[first][n] = '=';
        if (failed != 0) {
            return 127;
        }
    }
    argv[first - 1] = argv[1];
    return __real_main(argc - first + 1, argv + first - 1);
}
