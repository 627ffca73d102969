# A zenoh router, two planner replicas behind it (each with its own map store), and the robot side.
#   docker compose -f docker/compose.yaml up --build
# Clients connect to the router: tcp/localhost:7447 from the host.
name: planner

x-image: &image
  image: planner-service:latest
  build:
    context: ..
    dockerfile: docker/Dockerfile

services:
  router:
    <<: *image
    command: ["router", "--listen", "tcp/0.0.0.0:7447"]
    ports: ["7447:7447"]
    healthcheck:
      disable: true

  # Two planner replicas. Each keeps the uploaded maps in a volume of its own (--store), so a
  # restart (a crash, an update) brings them back; an upload to either reaches both.
  planner-a: &planner
    <<: *image
    command: ["serve", "--mode", "client", "--connect", "tcp/router:7447", "--workers", "2",
              "--id-file", "/tmp/planner-instance", "--store", "/var/lib/planner-service/maps"]
    environment:
      PLANNER_CONNECT: tcp/router:7447
    volumes: ["store-a:/var/lib/planner-service/maps"]
    depends_on: [router]
    restart: unless-stopped

  planner-b:
    <<: *planner
    volumes: ["store-b:/var/lib/planner-service/maps"]

  sim:
    <<: *image
    command: ["sim", "--map", "turtlebot3_world", "--pose", "-1.5", "-1.5", "0",
              "--mode", "client", "--connect", "tcp/router:7447"]
    depends_on: [router]
    healthcheck:
      disable: true

  controller:
    <<: *image
    command: ["controller", "--map", "turtlebot3_world", "--goal", "1.5", "1.5",
              "--connect", "tcp/router:7447", "--plot", "/data/drive.png", "--record", "/data/drive.mcap"]
    depends_on: [planner-a, planner-b, sim]
    volumes: ["./out:/data"]
    restart: "no"
    healthcheck:
      disable: true

volumes:
  store-a:
  store-b:
