/* gen_hdf5_external <data root> <outside dir>: writes HDF5 (netCDF-4)
 * files into the data root whose data would come from files in the
 * outside directory, and control files that are fine (the e2e test
 * tests/e2e/test_hdf5_external.py, docs/data.md "Data only from the data
 * root").
 *
 * Outside (never to be served):
 *   secret.raw   64 native floats 1000, 1001, ..., 1063
 *   outside.h5   an HDF5 file with dataset /T, 4x4x4 floats, the same values
 *   fifo         a FIFO: opening it for reading blocks until a writer comes,
 *                so a check that opens it never finishes
 * In the data root:
 *   ext_storage.nc    netCDF-4 (made by libnetcdf: var "good" 4x4x4 = 0..63)
 *                     plus dataset T whose raw data is secret.raw
 *                     (H5Pset_external)
 *   ext_link.nc       plain HDF5: /T is an external link to outside.h5:/T
 *   virtual.nc        plain HDF5: /T is a virtual dataset mapping outside.h5:/T
 *   nested_ub.nc      HDF5 with a 512-byte user block: /g/T uses external
 *                     storage (secret.raw)
 *   fifo_link.nc      /T is an external link into the FIFO
 *   fifo_virtual.nc   /T is a virtual dataset mapping the FIFO
 *   ud_link.nc        /T is a link of a user-defined type (class 200: its
 *                     traversal could open anything)
 *   good.nc           plain HDF5: /T 4x4x4 = 0..63 and a soft link /S -> /T
 *   good4.nc          netCDF-4 made by libnetcdf only: var "good" = 0..63
 * Exit status 0, or 1 with a message. */
#include <hdf5.h>
#include <netcdf.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#define N 4
#define NV (N * N * N)

static void die(const char *what)
{
    fprintf(stderr, "gen_hdf5_external: %s failed\n", what);
    exit(1);
}

#define CHECK(x)                                                                                            \
    do {                                                                                                    \
        if ((x) < 0)                                                                                        \
            die(#x);                                                                                        \
    } while (0)

static const hsize_t dims[3] = {N, N, N};

static void values(float *v, float base)
{
    for (int i = 0; i < NV; i++)
        v[i] = base + (float)i;
}

static hid_t create(const char *dir, const char *name, hid_t fcpl)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    hid_t f = H5Fcreate(path, H5F_ACC_TRUNC, fcpl, H5P_DEFAULT);
    if (f < 0)
        die(path);
    return f;
}

/* A dataset 4x4x4 float under loc named name, with dcpl; written with data
 * when data is not NULL. */
static void dataset(hid_t loc, const char *name, hid_t dcpl, const float *data)
{
    hid_t space = H5Screate_simple(3, dims, NULL);
    CHECK(space);
    hid_t d = H5Dcreate2(loc, name, H5T_NATIVE_FLOAT, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
    CHECK(d);
    if (data)
        CHECK(H5Dwrite(d, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, data));
    CHECK(H5Dclose(d));
    CHECK(H5Sclose(space));
}

static hid_t external_dcpl(const char *outside)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/secret.raw", outside);
    hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
    CHECK(dcpl);
    CHECK(H5Pset_external(dcpl, path, 0, NV * sizeof(float)));
    return dcpl;
}

static hid_t virtual_dcpl(const char *source)
{
    hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
    CHECK(dcpl);
    hid_t vspace = H5Screate_simple(3, dims, NULL), sspace = H5Screate_simple(3, dims, NULL);
    CHECK(vspace);
    CHECK(sspace);
    CHECK(H5Pset_virtual(dcpl, vspace, source, "/T", sspace));
    CHECK(H5Sclose(vspace));
    CHECK(H5Sclose(sspace));
    return dcpl;
}

/* The user-defined link class: traversal refused (a reader of the file
 * knows nothing of it anyway; it needs to be registered only to create
 * the link). */
#define UD_CLASS ((H5L_type_t)200)
static hid_t ud_traverse(const char *name, hid_t group, const void *data, size_t size, hid_t lapl, hid_t dxpl)
{
    (void)name, (void)group, (void)data, (void)size, (void)lapl, (void)dxpl;
    return -1;
}

/* A netCDF-4 file made by libnetcdf: dims z, y, x and float good(z, y, x). */
static void netcdf4(const char *root, const char *name)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", root, name);
    int ncid, d[3], var;
    float v[NV];
    values(v, 0);
    if (nc_create(path, NC_NETCDF4 | NC_CLOBBER, &ncid) != NC_NOERR || nc_def_dim(ncid, "z", N, &d[0]) ||
        nc_def_dim(ncid, "y", N, &d[1]) || nc_def_dim(ncid, "x", N, &d[2]) ||
        nc_def_var(ncid, "good", NC_FLOAT, 3, d, &var) || nc_put_var_float(ncid, var, v) || nc_close(ncid))
        die(path);
}

int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: gen_hdf5_external <data root> <outside dir>\n");
        return 2;
    }
    const char *root = argv[1], *outside = argv[2];
    char path[4096], source[4096];
    float secret[NV], plain[NV];
    values(secret, 1000);
    values(plain, 0);

    /* Outside. */
    snprintf(path, sizeof path, "%s/secret.raw", outside);
    FILE *f = fopen(path, "wb");
    if (!f || fwrite(secret, sizeof secret, 1, f) != 1 || fclose(f) != 0)
        die(path);
    hid_t file = create(outside, "outside.h5", H5P_DEFAULT);
    dataset(file, "T", H5P_DEFAULT, secret);
    CHECK(H5Fclose(file));
    snprintf(path, sizeof path, "%s/fifo", outside);
    if (mkfifo(path, 0600) != 0)
        die("mkfifo");

    /* (a) netCDF-4 with a dataset in external storage. */
    netcdf4(root, "ext_storage.nc");
    snprintf(path, sizeof path, "%s/ext_storage.nc", root);
    file = H5Fopen(path, H5F_ACC_RDWR, H5P_DEFAULT);
    CHECK(file);
    hid_t dcpl = external_dcpl(outside);
    dataset(file, "T", dcpl, NULL);
    CHECK(H5Pclose(dcpl));
    CHECK(H5Fclose(file));

    /* (b) an external link. */
    snprintf(source, sizeof source, "%s/outside.h5", outside);
    file = create(root, "ext_link.nc", H5P_DEFAULT);
    CHECK(H5Lcreate_external(source, "/T", file, "T", H5P_DEFAULT, H5P_DEFAULT));
    CHECK(H5Fclose(file));

    /* (c) a virtual dataset. */
    file = create(root, "virtual.nc", H5P_DEFAULT);
    dcpl = virtual_dcpl(source);
    dataset(file, "T", dcpl, NULL);
    CHECK(H5Pclose(dcpl));
    CHECK(H5Fclose(file));

    /* External storage in a group, behind a user block. */
    hid_t fcpl = H5Pcreate(H5P_FILE_CREATE);
    CHECK(fcpl);
    CHECK(H5Pset_userblock(fcpl, 512));
    file = create(root, "nested_ub.nc", fcpl);
    CHECK(H5Pclose(fcpl));
    hid_t g = H5Gcreate2(file, "g", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    CHECK(g);
    dcpl = external_dcpl(outside);
    dataset(g, "T", dcpl, NULL);
    CHECK(H5Pclose(dcpl));
    CHECK(H5Gclose(g));
    CHECK(H5Fclose(file));

    /* Links and mappings into the FIFO. */
    snprintf(source, sizeof source, "%s/fifo", outside);
    file = create(root, "fifo_link.nc", H5P_DEFAULT);
    CHECK(H5Lcreate_external(source, "/T", file, "T", H5P_DEFAULT, H5P_DEFAULT));
    CHECK(H5Fclose(file));
    file = create(root, "fifo_virtual.nc", H5P_DEFAULT);
    dcpl = virtual_dcpl(source);
    dataset(file, "T", dcpl, NULL);
    CHECK(H5Pclose(dcpl));
    CHECK(H5Fclose(file));

    /* A user-defined link. */
    const H5L_class_t ud = {.version = H5L_LINK_CLASS_T_VERS, .id = UD_CLASS, .comment = "splatd test",
                            .trav_func = ud_traverse};
    CHECK(H5Lregister(&ud));
    file = create(root, "ud_link.nc", H5P_DEFAULT);
    static const char target[] = "/etc/passwd";
    CHECK(H5Lcreate_ud(file, "T", UD_CLASS, target, sizeof target, H5P_DEFAULT, H5P_DEFAULT));
    CHECK(H5Fclose(file));

    /* (d) controls. */
    file = create(root, "good.nc", H5P_DEFAULT);
    dataset(file, "T", H5P_DEFAULT, plain);
    CHECK(H5Lcreate_soft("/T", file, "S", H5P_DEFAULT, H5P_DEFAULT));
    CHECK(H5Fclose(file));
    netcdf4(root, "good4.nc");
    return 0;
}
