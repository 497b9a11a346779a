/* The HDF5 guard (contract and why in hdf5_guard.h; docs/data.md, "Data
 * only from the data root").
 *
 * The walk: H5Lvisit over every link reachable from the root group (it
 * recurses through hard links only, each group once), refusing external
 * and user-defined links; then H5Ovisit over every object reachable
 * through hard links (each once), opening each dataset to read its
 * creation properties: a virtual layout or any external-storage entry is
 * refused.  Soft links name paths inside the file; what they reach through
 * an external link is caught at that link.  Nothing in the walk resolves an
 * external link (H5Lvisit and H5Ovisit do not follow them, datasets are
 * opened by the names of hard links), and the dataset access list refuses
 * to all the same (H5Pset_elink_cb): during the check no other file is
 * opened.  Opening a virtual dataset does not open its sources (HDF5 1.10
 * opens them at the first read or extent query, neither of which the guard
 * does; the e2e test maps one onto a FIFO, whose opening would block).
 *
 * Object references of HDF5 1.12 can name other files, but libnetcdf
 * neither reads reference-typed data as values nor follows references other
 * than its own dimension lists (same-file object references), so they are
 * not looked for. */
#include "server/data/hdf5_guard.h"

#include <errno.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <hdf5.h>

#define HDF5_SIGNATURE "\211HDF\r\n\032\n"

/* The link and object walks of HDF5 1.12 and later carry the newer info
 * structures; 1.10 (Debian's) has these names. */
#if H5_VERSION_GE(1, 12, 0)
typedef H5L_info2_t guard_link_info;
typedef H5O_info2_t guard_obj_info;
#define GUARD_LVISIT H5Lvisit2
#define GUARD_OVISIT(obj, cb, data) H5Ovisit3(obj, H5_INDEX_NAME, H5_ITER_NATIVE, cb, data, H5O_INFO_BASIC)
#else
typedef H5L_info_t guard_link_info;
typedef H5O_info_t guard_obj_info;
#define GUARD_LVISIT H5Lvisit
#define GUARD_OVISIT(obj, cb, data) H5Ovisit2(obj, H5_INDEX_NAME, H5_ITER_NATIVE, cb, data, H5O_INFO_BASIC)
#endif

bool hdf5_guard_is_hdf5(int fd)
{
    struct stat st;
    if (fstat(fd, &st) != 0)
        return true;
    char sig[8];
    for (off_t at = 0; at + (off_t)sizeof sig <= st.st_size; at = at ? at * 2 : 512) {
        ssize_t n = pread(fd, sig, sizeof sig, at);
        if (n < 0)
            return true;
        if (n == (ssize_t)sizeof sig && memcmp(sig, HDF5_SIGNATURE, sizeof sig) == 0)
            return true;
    }
    return false;
}

typedef struct walk {
    const char *relpath;
    hid_t dapl;
    sp_err *err;
    int rc;
} walk;

static herr_t check_link(hid_t group, const char *name, const guard_link_info *info, void *data)
{
    (void)group;
    walk *w = data;
    if (info->type == H5L_TYPE_HARD || info->type == H5L_TYPE_SOFT)
        return 0;
    if (info->type == H5L_TYPE_EXTERNAL)
        w->rc = sp_fail(w->err, SP_FORBIDDEN,
                        "%s: link '%s' is an external link (its object would be read from another file)",
                        w->relpath, name);
    else
        w->rc = sp_fail(w->err, SP_FORBIDDEN,
                        "%s: link '%s' is of a user-defined type (it could reach into another file)",
                        w->relpath, name);
    return 1; /* stop */
}

static herr_t check_object(hid_t obj, const char *name, const guard_obj_info *info, void *data)
{
    walk *w = data;
    if (info->type != H5O_TYPE_DATASET)
        return 0;
    hid_t d = H5Dopen2(obj, name, w->dapl);
    if (d < 0) {
        w->rc = sp_fail(w->err, SP_BAD_REQUEST,
                        "cannot open %s as netCDF (truncated or damaged?): HDF5 cannot open dataset '%s'",
                        w->relpath, name);
        return 1;
    }
    hid_t dcpl = H5Dget_create_plist(d);
    int nexternal = dcpl >= 0 ? H5Pget_external_count(dcpl) : -1;
    H5D_layout_t layout = dcpl >= 0 ? H5Pget_layout(dcpl) : H5D_LAYOUT_ERROR;
    if (dcpl >= 0)
        H5Pclose(dcpl);
    H5Dclose(d);
    if (nexternal < 0 || layout == H5D_LAYOUT_ERROR)
        w->rc = sp_fail(w->err, SP_BAD_REQUEST,
                        "cannot open %s as netCDF (truncated or damaged?): HDF5 cannot read the layout of "
                        "dataset '%s'",
                        w->relpath, name);
    else if (layout == H5D_VIRTUAL)
        w->rc = sp_fail(w->err, SP_FORBIDDEN,
                        "%s: dataset '%s' is a virtual dataset (its data would be read from other files)",
                        w->relpath, name);
    else if (nexternal > 0)
        w->rc = sp_fail(w->err, SP_FORBIDDEN,
                        "%s: dataset '%s' uses external storage (its data would be read from another file)",
                        w->relpath, name);
    return w->rc ? 1 : 0;
}

/* Called by HDF5 before it would open the target of an external link:
 * failing stops the traversal. */
static herr_t refuse_external_link(const char *parent_file, const char *parent_group, const char *child_file,
                                   const char *child_object, unsigned *acc_flags, hid_t fapl, void *data)
{
    (void)parent_file, (void)parent_group, (void)child_file, (void)child_object, (void)acc_flags, (void)fapl,
        (void)data;
    return -1;
}

/* 503 when the process is out of descriptors (HDF5 does not say why an open
 * failed; a dup of the same file tells), else rc. */
static int unless_out_of_descriptors(int fd, const char *relpath, int rc, sp_err *err)
{
    int probe = dup(fd);
    if (probe >= 0) {
        close(probe);
        return rc;
    }
    int e = errno;
    if (e == EMFILE || e == ENFILE || e == ENOMEM)
        return sp_fail(err, SP_BUSY, "cannot check %s now: %s; try again later", relpath, strerror(e));
    return rc;
}

int hdf5_guard_check(int fd, const char *relpath, sp_err *err)
{
    if (!hdf5_guard_is_hdf5(fd))
        return 0; /* classic netCDF cannot refer to other files */

    /* Nothing HDF5 says about a hostile file goes to stderr (the reader's
     * is /dev/null anyway); the caller's setting comes back at the end. */
    H5E_auto2_t saved_func = NULL;
    void *saved_data = NULL;
    H5Eget_auto2(H5E_DEFAULT, &saved_func, &saved_data);
    H5Eset_auto2(H5E_DEFAULT, NULL, NULL);

    int rc = 0;
    char path[64];
    snprintf(path, sizeof path, "/proc/self/fd/%d", fd);
    hid_t fapl = H5Pcreate(H5P_FILE_ACCESS);
    hid_t dapl = H5Pcreate(H5P_DATASET_ACCESS);
    if (fapl < 0 || dapl < 0 || H5Pset_fclose_degree(fapl, H5F_CLOSE_STRONG) < 0 ||
        H5Pset_elink_cb(dapl, refuse_external_link, NULL) < 0) {
        rc = sp_fail(err, SP_INTERNAL, "cannot check %s: HDF5 property lists failed", relpath);
        goto done;
    }
#if H5_VERSION_GE(1, 10, 7)
    /* A read-only look takes no lock (and needs none to work). */
    H5Pset_file_locking(fapl, false, true);
#endif
    hid_t file = H5Fopen(path, H5F_ACC_RDONLY, fapl);
    if (file < 0) {
        rc = sp_fail(err, SP_BAD_REQUEST, "cannot open %s as netCDF (truncated or damaged?): HDF5 cannot open it",
                     relpath);
        rc = unless_out_of_descriptors(fd, relpath, rc, err);
        goto done;
    }
    walk w = {.relpath = relpath, .dapl = dapl, .err = err, .rc = 0};
    herr_t lr = GUARD_LVISIT(file, H5_INDEX_NAME, H5_ITER_NATIVE, check_link, &w);
    if (!w.rc && lr < 0)
        w.rc = sp_fail(err, SP_BAD_REQUEST,
                       "cannot open %s as netCDF (truncated or damaged?): HDF5 cannot read its links", relpath);
    if (!w.rc) {
        herr_t orr = GUARD_OVISIT(file, check_object, &w);
        if (!w.rc && orr < 0)
            w.rc = sp_fail(err, SP_BAD_REQUEST,
                           "cannot open %s as netCDF (truncated or damaged?): HDF5 cannot read its objects",
                           relpath);
    }
    rc = w.rc;
    H5Fclose(file);
done:
    if (dapl >= 0)
        H5Pclose(dapl);
    if (fapl >= 0)
        H5Pclose(fapl);
    H5Eset_auto2(H5E_DEFAULT, saved_func, saved_data);
    return rc;
}
