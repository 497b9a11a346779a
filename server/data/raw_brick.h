/* Raw bricks: a headerless file of nx*ny*nz elements, x fastest, little-
 * endian, of type uint8, uint16, int16 or float32 (the layout of the classic
 * volume-rendering test volumes: neghip, fuel, bucky, walnut ...).  Opened
 * with dataset_open_raw (dataset.h); read with pread from the descriptor
 * OPEN opened (ds_open_file), the one file only. */
#ifndef SPLATD_RAW_BRICK_H
#define SPLATD_RAW_BRICK_H

#include <stddef.h>

#include <netcdf.h>

/* "uint8" -> NC_UBYTE, "uint16" -> NC_USHORT, "int16" -> NC_SHORT,
 * "float32" -> NC_FLOAT; NC_NAT when unknown. */
nc_type raw_type_parse(const char *name);
/* The protocol's name of a raw element type ("uint8" ...), or NULL. */
const char *raw_type_name(nc_type t);

#endif
