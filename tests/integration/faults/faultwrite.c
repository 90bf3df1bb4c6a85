/* An LD_PRELOAD write layer for fault-injection tests (in the spirit of SQLite's I/O-error tests).
 *
 * Every write to a file whose path starts with the armed prefix is counted; the Nth (and, with ENOSPC,
 * every later one: a full disk stays full) fails with the armed errno. Python drives it through ctypes:
 * faults_arm(prefix, n, errno) (n = 0: count only) and faults_count(). Covers write, pwrite, writev,
 * pwritev, sendfile, copy_file_range, fallocate and ftruncate (growing), the calls HDF5, Arrow, zarr and
 * Python's io make. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <string.h>
#include <sys/sendfile.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/uio.h>
#include <unistd.h>

static char prefix[4096];
static size_t prefix_len;
static long fail_at, count;
static int fail_errno, failing;

void faults_arm(const char *p, long n, int err) {
    strncpy(prefix, p ? p : "", sizeof prefix - 1);
    prefix_len = strlen(prefix);
    __atomic_store_n(&count, 0, __ATOMIC_SEQ_CST);
    fail_at = n;
    fail_errno = err;
    failing = 0;
}

long faults_count(void) { return __atomic_load_n(&count, __ATOMIC_SEQ_CST); }

static int targeted(int fd) {
    if (!prefix_len) return 0;
    char link[64], path[4096];
    snprintf(link, sizeof link, "/proc/self/fd/%d", fd);
    ssize_t n = readlink(link, path, sizeof path - 1);
    if (n <= 0) return 0;
    path[n] = 0;
    return strncmp(path, prefix, prefix_len) == 0;
}

/* 1 when this call must fail (errno set) */
static int fault(int fd) {
    if (!targeted(fd)) return 0;
    long k = __atomic_add_fetch(&count, 1, __ATOMIC_SEQ_CST);
    if (fail_at <= 0) return 0;
    if (k == fail_at || (failing && fail_errno == ENOSPC)) {
        failing = 1;
        errno = fail_errno;
        return 1;
    }
    return 0;
}

#define REAL(name, ret, ...) \
    static ret (*real_##name)(__VA_ARGS__); \
    if (!real_##name) real_##name = (ret(*)(__VA_ARGS__))dlsym(RTLD_NEXT, #name)

ssize_t write(int fd, const void *buf, size_t n) {
    REAL(write, ssize_t, int, const void *, size_t);
    if (fault(fd)) return -1;
    return real_write(fd, buf, n);
}

ssize_t pwrite(int fd, const void *buf, size_t n, off_t off) {
    REAL(pwrite, ssize_t, int, const void *, size_t, off_t);
    if (fault(fd)) return -1;
    return real_pwrite(fd, buf, n, off);
}

ssize_t pwrite64(int fd, const void *buf, size_t n, off_t off) {
    REAL(pwrite64, ssize_t, int, const void *, size_t, off_t);
    if (fault(fd)) return -1;
    return real_pwrite64(fd, buf, n, off);
}

ssize_t writev(int fd, const struct iovec *iov, int cnt) {
    REAL(writev, ssize_t, int, const struct iovec *, int);
    if (fault(fd)) return -1;
    return real_writev(fd, iov, cnt);
}

ssize_t pwritev(int fd, const struct iovec *iov, int cnt, off_t off) {
    REAL(pwritev, ssize_t, int, const struct iovec *, int, off_t);
    if (fault(fd)) return -1;
    return real_pwritev(fd, iov, cnt, off);
}

ssize_t pwritev64(int fd, const struct iovec *iov, int cnt, off_t off) {
    REAL(pwritev64, ssize_t, int, const struct iovec *, int, off_t);
    if (fault(fd)) return -1;
    return real_pwritev64(fd, iov, cnt, off);
}

ssize_t sendfile(int out, int in, off_t *off, size_t n) {
    REAL(sendfile, ssize_t, int, int, off_t *, size_t);
    if (fault(out)) return -1;
    return real_sendfile(out, in, off, n);
}

ssize_t sendfile64(int out, int in, off_t *off, size_t n) {
    REAL(sendfile64, ssize_t, int, int, off_t *, size_t);
    if (fault(out)) return -1;
    return real_sendfile64(out, in, off, n);
}

ssize_t copy_file_range(int in, off_t *ioff, int out, off_t *ooff, size_t n, unsigned int flags) {
    REAL(copy_file_range, ssize_t, int, off_t *, int, off_t *, size_t, unsigned int);
    if (fault(out)) return -1;
    return real_copy_file_range(in, ioff, out, ooff, n, flags);
}

int fallocate(int fd, int mode, off_t off, off_t len) {
    REAL(fallocate, int, int, int, off_t, off_t);
    if (fault(fd)) return -1;
    return real_fallocate(fd, mode, off, len);
}

int posix_fallocate(int fd, off_t off, off_t len) {
    REAL(posix_fallocate, int, int, off_t, off_t);
    if (fault(fd)) return errno;
    return real_posix_fallocate(fd, off, len);
}

int ftruncate(int fd, off_t len) {
    REAL(ftruncate, int, int, off_t);
    struct stat st;
    if (fstat(fd, &st) == 0 && len > st.st_size && fault(fd)) return -1;
    return real_ftruncate(fd, len);
}

int ftruncate64(int fd, off_t len) {
    REAL(ftruncate64, int, int, off_t);
    struct stat st;
    if (fstat(fd, &st) == 0 && len > st.st_size && fault(fd)) return -1;
    return real_ftruncate64(fd, len);
}
