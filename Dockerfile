# gaitloop application image. No Docker engine runs on the development machines, so this file is
# kept conventional and is validated only through `docker-compose config` in the test suite.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 \
    UV_PROJECT_ENVIRONMENT=/opt/venv UV_COMPILE_BYTECODE=1 PATH="/opt/venv/bin:$PATH"
RUN pip install --no-cache-dir uv==0.13.15
WORKDIR /app
COPY pyproject.toml uv.lock README.md ./
RUN uv sync --frozen --no-dev --no-install-project
# .dockerignore keeps this to backend/, frontend/, migrations/ and the project files.
COPY . .
RUN uv sync --frozen --no-dev && useradd --create-home --uid 10001 gaitloop \
    && mkdir -p /app/var && chown gaitloop /app/var
USER gaitloop
EXPOSE 8000 8081
# uvicorn believes X-Forwarded-For/-Proto from 127.0.0.1 unless FORWARDED_ALLOW_IPS says
# otherwise: here nobody, as GAITLOOP_TRUSTED_PROXIES (empty); set both to a proxy's address.
ENV GAITLOOP_HOST=0.0.0.0 FORWARDED_ALLOW_IPS=""
# Standalone `docker run` migrates then serves; docker-compose.yml runs a migrate step first.
CMD ["sh", "-c", "gaitloop db upgrade && gaitloop serve"]
