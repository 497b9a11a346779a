# splatd: remote parallel volume rendering.
#   make          build bin/splatd, bin/splatview and the demo dataset
#   make run      install deps, build, serve the demo data on 127.0.0.1:7528
#   make test     install deps, build, run every test (ASan+UBSan; see the test rule)
#   make test-unit / test-e2e / test-asan   parts of make test (below)
#   make bench    benchmarks (medians, side-by-side with VolPack)
#   make fuzz     libFuzzer harnesses, FUZZ_SECONDS (default 60) each
#   make install PREFIX=/usr/local
#
# Sources are picked up by directory: server/<wing>/*.c -> splatd (the wings
# daemon, data, render, parallel; docs/design.md "The wings"), client/*.c ->
# splatview, proto/*.c and shared/*.c -> both.  A file per concern; adding a
# file (or a wing) needs no Makefile change.

CC      ?= cc
PREFIX  ?= /usr/local
BUILD   ?= build
BIN     ?= bin
VERSION := 0.1.0

# udunits: Debian's pkg-config name for udunits2 (libudunits2-dev).
# libturbojpeg: JPEG frames (libturbojpeg0-dev, TurboJPEG API 2.1): the server
# encodes them, splatview decodes them.
SERVER_PKGS := libevent libevent_pthreads netcdf hdf5 zlib libpng udunits libturbojpeg
CLIENT_PKGS := x11 xext zlib libpng libturbojpeg

# Recursive (=) so pkg-config runs only when a recipe needs it, after deps.
WARN     = -Wall -Wextra -Werror -Wshadow -Wno-unused-parameter
BASEFLAGS = -std=c11 -D_POSIX_C_SOURCE=200809L -D_DEFAULT_SOURCE -DSPLATD_VERSION=\"$(VERSION)\" \
           -I. -O2 -g $(WARN) -pthread -DSPLATD_DEFAULT_DATA_ROOT=\"$(abspath $(BUILD))/demo\" -DSPLATD_DEFAULT_WEB_ROOT=\"$(abspath web)\"
EXTRA_CFLAGS ?=
# MPI (Open MPI: libopenmpi-dev's mpi-c.pc) when present: splatd --mpi and
# server/parallel/transport_mpi.c; without it the build works and --mpi says
# it is not available (docs/parallel.md, "Transport over MPI").
MPI_PKG       = $(shell pkg-config --exists mpi-c 2>/dev/null && echo mpi-c)
MPI_CFLAGS    = $(if $(MPI_PKG),-DSPLATD_HAVE_MPI $(shell pkg-config --cflags mpi-c))
MPI_LIBS      = $(if $(MPI_PKG),$(shell pkg-config --libs mpi-c))
SERVER_CFLAGS = $(BASEFLAGS) $(shell pkg-config --cflags $(SERVER_PKGS)) $(MPI_CFLAGS) $(EXTRA_CFLAGS)
SERVER_LIBS   = $(shell pkg-config --libs $(SERVER_PKGS)) $(MPI_LIBS) -lm -pthread
CLIENT_CFLAGS = $(BASEFLAGS) $(shell pkg-config --cflags $(CLIENT_PKGS)) $(EXTRA_CFLAGS)
CLIENT_LIBS   = $(shell pkg-config --libs $(CLIENT_PKGS)) -lm -pthread

COMMON_SRC := $(wildcard proto/*.c) $(wildcard shared/*.c)
SERVER_SRC := $(filter-out server/daemon/main.c,$(wildcard server/*/*.c))
CLIENT_SRC := $(wildcard client/*.c)

COMMON_OBJ := $(COMMON_SRC:%.c=$(BUILD)/%.o)
SERVER_OBJ := $(SERVER_SRC:%.c=$(BUILD)/%.o)
CLIENT_OBJ := $(CLIENT_SRC:%.c=$(BUILD)/%.o)

UNIT_SRC  := $(wildcard tests/unit/test_*.c)
UNIT_BIN  := $(UNIT_SRC:tests/unit/%.c=$(BUILD)/tests/%)
TOOL_SRC  := $(wildcard tests/tools/*.c)
TOOL_BIN  := $(TOOL_SRC:tests/tools/%.c=$(BUILD)/tools/%)

BENCH_SRC := $(wildcard tests/bench/*.c)
BENCH_BIN := $(BENCH_SRC:tests/bench/%.c=$(BUILD)/bench/%)

# Fuzz harnesses (tests/fuzz/fuzz_*.c, docs/testing.md "Fuzzing"): built
# with libFuzzer by make fuzz (FUZZ_ENGINE=1), else with a main() that
# replays files (make test runs the corpus and the crashes through them).
FUZZ_SRC   := $(wildcard tests/fuzz/fuzz_*.c)
FUZZ_BIN   := $(FUZZ_SRC:tests/fuzz/%.c=$(BUILD)/fuzz/%)
FUZZ_ENGINE ?=
FUZZ_SECONDS ?= 60
ASAN_FLAGS := -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined
FUZZ_SAN := $(ASAN_FLAGS)

DEMO := $(BUILD)/demo/atmos_demo.nc

.PHONY: tools-bin bench-bin units fuzz-bin all deps deps-test deps-bench deps-fuzz run test test-unit test-e2e test-asan bench fuzz install clean

all: $(BIN)/splatd $(if $(CLIENT_SRC),$(BIN)/splatview) $(DEMO)

deps:
	@sh tools/deps.sh build
deps-test:
	@sh tools/deps.sh test
deps-bench:
	@sh tools/deps.sh bench
deps-fuzz:
	@sh tools/deps.sh fuzz

$(BUILD)/%.o: %.c
	@mkdir -p $(dir $@)
	$(CC) $(if $(filter client/%,$<),$(CLIENT_CFLAGS),$(SERVER_CFLAGS)) -MMD -MP -c $< -o $@

$(BIN)/splatd: $(BUILD)/server/daemon/main.o $(SERVER_OBJ) $(COMMON_OBJ)
	@mkdir -p $(dir $@)
	$(CC) $^ -o $@ $(SERVER_LIBS) $(EXTRA_CFLAGS)

$(BIN)/splatview: $(CLIENT_OBJ) $(COMMON_OBJ)
	@mkdir -p $(dir $@)
	$(CC) $^ -o $@ $(CLIENT_LIBS) $(EXTRA_CFLAGS)

# Unit tests link against every server object except main.o, and the
# client's frame decoders (client/framedec.c: zlib, libturbojpeg) and model
# (client/model.c: the vocabulary test holds it to the server's).
$(BUILD)/tests/%: tests/unit/%.c $(SERVER_OBJ) $(COMMON_OBJ) $(BUILD)/client/framedec.o \
                  $(BUILD)/client/model.o
	@mkdir -p $(dir $@)
	$(CC) $(SERVER_CFLAGS) $(shell pkg-config --cflags cmocka) $^ -o $@ $(SERVER_LIBS) $(shell pkg-config --libs cmocka libturbojpeg)

# Test/benchmark tools (data generators, image comparison) link like tests.
$(BUILD)/tools/%: tests/tools/%.c $(SERVER_OBJ) $(COMMON_OBJ)
	@mkdir -p $(dir $@)
	$(CC) $(SERVER_CFLAGS) $^ -o $@ $(SERVER_LIBS)

$(DEMO): $(BUILD)/tools/gen_demo
	@mkdir -p $(dir $@)
	$(BUILD)/tools/gen_demo $@

# Benchmarks may link VolPack (the peer measured side by side).
$(BUILD)/bench/%: tests/bench/%.c tests/bench/bench_common.h $(SERVER_OBJ) $(COMMON_OBJ)
	@mkdir -p $(dir $@)
	$(CC) $(SERVER_CFLAGS) $(filter-out %.h,$^) -o $@ $(SERVER_LIBS) -lvolpack

# A harness links the server objects and the client's network code (the
# FRAME decoders' caller) and decoders.
$(BUILD)/fuzz/%: tests/fuzz/%.c tests/fuzz/fuzz_util.h tests/fuzz/replay_main.c $(SERVER_OBJ) $(COMMON_OBJ) $(BUILD)/client/net.o $(BUILD)/client/framedec.o
	@mkdir -p $(dir $@)
	$(CC) $(SERVER_CFLAGS) -DFUZZ_REPO_DIR=\"$(CURDIR)\" $(filter-out %.h tests/fuzz/replay_main.c,$^) \
	   $(if $(FUZZ_ENGINE),-fsanitize=fuzzer,tests/fuzz/replay_main.c) -o $@ $(SERVER_LIBS) $(shell pkg-config --libs libturbojpeg)

tools-bin: $(TOOL_BIN)
fuzz-bin: $(FUZZ_BIN)
bench-bin: $(BENCH_BIN)
units: $(UNIT_BIN)

run: deps
	@$(MAKE) --no-print-directory all
	@echo "splatd: serving $(DEMO) data on 127.0.0.1:7528"
	@echo "talk to it:  printf 'LIST\nOPEN atmos_demo.nc\nINFO\nQUIT\n' | nc 127.0.0.1 7528"
	@mkdir -p out
	$(BIN)/splatd --data-root $(BUILD)/demo --out-dir out

# make test: two builds, each once, with -j$(JOBS): the normal one (gcc) and
# an ASan+UBSan one (clang, in build-asan/: splatd, splatview, the tools, the
# unit tests and the fuzz replay harnesses).  Then tests/run_all.py in $(TEST_JOBS)
# processes, ending with one line "N passed, M failed":
#  - the unit tests against both builds (seconds; the compilers differ);
#  - every end-to-end test once, against the sanitized splatd and splatview:
#    the same assertions as against the normal build, plus memory errors,
#    leaks and undefined behaviour, so a second pass against the normal
#    build would only add minutes.  The few tests ASan defeats (a memory-
#    growth bound: its quarantine holds freed memory) are marked
#    skip_sanitized and run against the normal build instead;
#  - the fuzz corpus and crashes through the sanitized harnesses.
# Timing-sensitive modules run alone, after the rest (run_all.py, SERIAL).
JOBS ?= 2
TEST_JOBS ?= 2
ASAN_MAKE = $(MAKE) --no-print-directory BUILD=build-asan BIN=build-asan/bin CC=clang \
            EXTRA_CFLAGS="$(ASAN_FLAGS)"
ASAN_BINS := build-asan/bin/splatd $(if $(CLIENT_SRC),build-asan/bin/splatview)

test: deps-test
	@$(MAKE) --no-print-directory -j$(JOBS) all tools-bin units
	@$(ASAN_MAKE) -j$(JOBS) $(ASAN_BINS) tools-bin units fuzz-bin
	@python3 tests/run_all.py --jobs $(TEST_JOBS)

# The unit tests alone, against both builds.
test-unit: deps-test
	@$(MAKE) --no-print-directory -j$(JOBS) units $(DEMO)
	@$(ASAN_MAKE) -j$(JOBS) units
	@python3 tests/run_all.py --only unit --jobs $(TEST_JOBS)

# The end-to-end tests alone (sanitized; the skip_sanitized ones normal).
test-e2e: deps-test
	@$(MAKE) --no-print-directory -j$(JOBS) all tools-bin
	@$(ASAN_MAKE) -j$(JOBS) $(ASAN_BINS) tools-bin
	@python3 tests/run_all.py --only e2e --jobs $(TEST_JOBS)

# Everything that runs sanitized, and nothing else: unit, e2e, fuzz replay.
test-asan: deps-test
	@$(MAKE) --no-print-directory -j$(JOBS) tools-bin $(DEMO)
	@$(ASAN_MAKE) -j$(JOBS) $(ASAN_BINS) tools-bin units fuzz-bin
	@python3 tests/run_all.py --asan-only --jobs $(TEST_JOBS)

# make fuzz: each harness for FUZZ_SECONDS under libFuzzer+ASan+UBSan; new
# crashes are copied to tests/fuzz/crashes/<harness>/ (commit them: make
# test replays them).
fuzz: deps-fuzz
	@$(MAKE) --no-print-directory all
	@$(MAKE) --no-print-directory BUILD=build-fuzz BIN=build-fuzz/bin CC=clang FUZZ_ENGINE=1 \
	   EXTRA_CFLAGS="-fsanitize=fuzzer-no-link $(FUZZ_SAN)" fuzz-bin
	@FUZZ_SECONDS=$(FUZZ_SECONDS) python3 tests/fuzz/run_fuzz.py build-fuzz/fuzz

bench: deps-bench
	@$(MAKE) --no-print-directory all tools-bin bench-bin
	@python3 tests/bench/run_bench.py

install: all
	install -d $(DESTDIR)$(PREFIX)/bin $(DESTDIR)$(PREFIX)/share/man/man1
	install -m 755 $(BIN)/splatd $(DESTDIR)$(PREFIX)/bin/
	$(if $(CLIENT_SRC),install -m 755 $(BIN)/splatview $(DESTDIR)$(PREFIX)/bin/)
	install -m 644 docs/*.1 $(DESTDIR)$(PREFIX)/share/man/man1/

clean:
	rm -rf build build-asan build-fuzz bin

-include $(shell find $(BUILD) -name '*.d' 2>/dev/null)
