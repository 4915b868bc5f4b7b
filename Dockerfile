# dolfinx_preform on Debian trixie's own DOLFINx (python3-dolfinx 0.9).
#
#   docker build -t dolfinx-preform .
#   docker run --rm -v "$PWD/out:/out" dolfinx-preform                 # the bias-extension demo
#   docker run --rm -v "$PWD/out:/out" -e PREFORM_DEMO_CELL=2/3 dolfinx-preform   # coarse mesh
#   docker run --rm -v "$PWD/out:/out" dolfinx-preform \
#       preform run bias-extension --out /out/bias --set loading.max_elongation=0.1
#   docker run --rm dolfinx-preform mpiexec -n 2 python scripts/pytest_mpi.py -q -m "not slow"
#
# The install steps are scripts/debian_install.sh, which CI also runs in a debootstrap
# root (scripts/ci_debian.sh), so what CI tests is what this image installs.
# Units of every result: inch, lbf, s, psi.
FROM debian:trixie

COPY . /opt/src
RUN bash /opt/src/scripts/debian_install.sh /opt/src /opt/preform \
    && rm -rf /var/lib/apt/lists/*

# the venv (system site packages: Debian's DOLFINx) first on PATH; Open MPI as root
ENV PATH=/opt/preform/bin:$PATH \
    OMPI_ALLOW_RUN_AS_ROOT=1 \
    OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 \
    PREFORM_DEMO_OUT=/out \
    MPLBACKEND=Agg

WORKDIR /opt/src
VOLUME /out
# the bias-extension demo (demos/bias_extension.py): results and pictures in /out/run
CMD ["python", "demos/bias_extension.py"]
