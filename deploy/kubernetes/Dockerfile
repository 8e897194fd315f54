# The image the Kubernetes manifests run: this project, installed as `make install`
# does, with the PostgreSQL driver. Built from the project's root:
#   docker build -f deploy/kubernetes/Dockerfile -t lunar-sweeper .
# torch comes from PyPI, whose Linux build carries CUDA (it runs on CPU as well);
# for a smaller image pass PyTorch's CPU-only wheel index as --build-arg TORCH_INDEX=...
FROM python:3.11-slim
ARG TORCH_INDEX=""
WORKDIR /app
RUN pip install --no-cache-dir ${TORCH_INDEX:+--index-url "$TORCH_INDEX"} "torch==2.13.0"
COPY pyproject.toml README.md ./
COPY agents agents
COPY sweeper sweeper
COPY search_spaces search_spaces
RUN pip install --no-cache-dir -e ".[postgres]"
ENV OMP_NUM_THREADS=1 PYTHONUNBUFFERED=1
ENTRYPOINT ["sweeper"]
