/* ----------------------------------------------------------------------
   demcross styles for LIGGGHTS-PUBLIC 3.8 (LAMMPS-derived)

   StepPath: a file of two native doubles per step for steps 0, 1, 2, ...
   (demcross writes the platen path and the grip path so, from demcross.law,
   the numbers every engine is given). Every rank opens it and reads the row
   of a step when it needs it (one pread of 16 bytes), so a long run costs
   no memory for it. Every rank sees the same file, so a bad one stops all
   of them alike (error->all, which also gets the message into the log;
   error->one's MPI_Abort lost it from a piped screen).

   SPDX-License-Identifier: GPL-2.0-or-later
   This program is free software; you can redistribute it and/or modify it
   under the terms of the GNU General Public License as published by the
   Free Software Foundation; either version 2 of the License, or (at your
   option) any later version. It is distributed WITHOUT ANY WARRANTY; see
   the GNU General Public License for details.
------------------------------------------------------------------------- */

#ifndef LMP_DEMCROSS_STEP_PATH_H
#define LMP_DEMCROSS_STEP_PATH_H

#include <cstdio>
#include <fcntl.h>
#include <unistd.h>
#include <sys/stat.h>
#include "lmptype.h"
#include "error.h"

namespace LAMMPS_NS {

class StepPath {
 public:
  // fix: "Fix platens"; kind: "platen path"; columns: "(bottom, top)", for the messages
  StepPath(Error *error, const char *file, const char *fix, const char *kind, const char *columns)
    : error(error), fix(fix), kind(kind), fd(-1), rows(0), row_step(-1)
  {
    char message[512];
    row[0] = row[1] = 0.0;
    fd = open(file,O_RDONLY);
    struct stat info;
    if (fd < 0 || fstat(fd,&info) != 0) {
      snprintf(message,sizeof(message),"%s cannot open %s file %s",fix,kind,file);
      error->all(FLERR,message);
    }
    if (info.st_size <= 0 || info.st_size % (2 * sizeof(double)) != 0) {
      snprintf(message,sizeof(message),"%s: %s file %s is not pairs of doubles %s for steps 0, 1, ...",
               fix,kind,file,columns);
      error->all(FLERR,message);
    }
    rows = (bigint) (info.st_size / (2 * sizeof(double)));
  }

  ~StepPath() { if (fd >= 0) close(fd); }

  // the row of step n
  const double *at(bigint n)
  {
    if (n == row_step) return row;
    char message[512];
    if (n < 0 || n >= rows) {
      snprintf(message,sizeof(message),"%s: the run goes beyond the last step of its %s file",fix,kind);
      error->all(FLERR,message);
    }
    const off_t offset = (off_t) n * (off_t) sizeof(row);
    if (pread(fd,row,sizeof(row),offset) != (ssize_t) sizeof(row)) {
      snprintf(message,sizeof(message),"%s: cannot read the %s file",fix,kind);
      error->one(FLERR,message);
    }
    row_step = n;
    return row;
  }

 private:
  Error *error;
  const char *fix, *kind;
  int fd;
  bigint rows;
  bigint row_step;
  double row[2];
};

}

#endif
