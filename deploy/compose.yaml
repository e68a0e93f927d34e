# A service container and a producer container sharing iceoryx2's shared memory.
# Both need the same /dev/shm (ipc: host, or the service's IPC namespace) and the same /tmp/iceoryx2
# (service, node and event files). Run from the repository root: docker compose -f deploy/compose.yaml up
services:
  cofinet-service:
    build:
      context: ..
      dockerfile: deploy/Containerfile
    image: cofinet:latest
    # The producer joins this IPC namespace; shm_size bounds all shared memory of both containers:
    # a 500k-point client reserves about 40 MB (power-of-two pools), so allow ~64 MB per client.
    ipc: shareable
    shm_size: "2gb"
    volumes:
      - iceoryx2:/tmp/iceoryx2
      - ./cofinet.toml:/etc/cofinet/cofinet.toml:ro
      # The config uses the weights compiled into the binary. For the official checkpoint, add
      #   - ./weights:/var/lib/cofinet:ro   (a folder holding best_3dmatch.pth)
      # and set `weights` and `preset` in cofinet.toml.
    stop_signal: SIGTERM
    stop_grace_period: 40s
    restart: unless-stopped
    healthcheck:
      test: ["CMD", "/usr/local/bin/cofinet-client", "--timeout", "2", "status"]
      interval: 10s
      timeout: 5s
      retries: 3

  producer:
    image: cofinet:latest
    depends_on:
      cofinet-service:
        condition: service_healthy
    ipc: "service:cofinet-service"
    volumes:
      - iceoryx2:/tmp/iceoryx2
    entrypoint: ["/usr/local/bin/cofinet-client", "--no-spawn"]
    command: ["register", "--demo", "--json"]

volumes:
  iceoryx2:
