# Build the reference codec and its test runner with the flags CI uses.
#   make            build wil_runner (and libwheelintent_link.a)
#   make test       check every vector in ../vectors.json through the runner (needs the wheelintent package: make test PYTHON=../../.venv/bin/python)
CC ?= gcc
PYTHON ?= python3
CFLAGS ?= -std=c99 -Wall -Wextra -Werror -pedantic -O2

all: wil_runner libwheelintent_link.a

wheelintent_link.o: wheelintent_link.c wheelintent_link.h
	$(CC) $(CFLAGS) -c -o $@ wheelintent_link.c

libwheelintent_link.a: wheelintent_link.o
	ar rcs $@ $^

wil_runner: wil_runner.c wheelintent_link.c wheelintent_link.h
	$(CC) $(CFLAGS) -o $@ wil_runner.c wheelintent_link.c

test: wil_runner
	$(PYTHON) -m wheelintent.firmware_link.c_runner ./wil_runner ../vectors.json

clean:
	rm -f wil_runner wheelintent_link.o libwheelintent_link.a

.PHONY: all test clean
